"""The simulator's markers in-process: what it draws, at the rate it is told, changed live.

The simulator alone (no loop: it offers its first step and holds it) publishes on
``visualization`` a MarkerArray in ``world_ned`` with the hull at the vehicle's
pose and one thrust arrow per thruster from the thruster's position; setting
``visualization_rate_hz`` to 0 stops them and a rate brings them back; a rate out
of range is refused with a reason. The flown path, grown point by point, goes out
in every ``PATH_EVERY``-th array and is the simulator's trail each time, across
its decimations.
"""

import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import MarkerArray

from auv_reconfig.core.scene import Trail
from auv_reconfig.graph import names
from auv_reconfig.nodes.simulator import PATH_EVERY, SimulatorNode
from auv_reconfig.ros.qos import VISUAL_QOS

pytestmark = pytest.mark.ros


def _spin(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)


def test_markers_at_the_rate_set_live(context):
    sim = SimulatorNode(context=context, namespace='auv', parameter_overrides=[
        Parameter('visualization_rate_hz', value=20.0)])
    listener = rclpy.create_node('listener', namespace='auv', context=context)
    got = []
    listener.create_subscription(MarkerArray, names.VISUALIZATION, got.append, VISUAL_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(listener)
    try:
        end = time.monotonic() + 20.0
        while not got and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert got, 'no markers'
        array = got[-1]
        by = {(m.ns, m.id): m for m in array.markers}
        assert {m.header.frame_id for m in array.markers} == {'world_ned'}
        hull = by[('hull', 0)]
        eta = sim.plant.eta
        assert [hull.pose.position.x, hull.pose.position.y, hull.pose.position.z] == \
            pytest.approx(eta[:3])
        assert sorted(i for ns, i in by if ns == 'thrust') == list(range(sim.plant.n))
        assert all(len(by[('thrust', i)].points) == 2 for i in range(sim.plant.n))
        # One step offered and held: nothing new to draw, so nothing more is sent.
        n = len(got)
        _spin(executor, 0.5)
        assert len(got) == n
        (ok,) = sim.set_parameters([Parameter('visualization_rate_hz', value=0.0)])
        assert ok.successful and sim._vis_timer is None
        (ok,) = sim.set_parameters([Parameter('visualization_rate_hz', value=2.0)])
        assert ok.successful and sim._vis_timer is not None
        (bad,) = sim.set_parameters([Parameter('visualization_rate_hz', value=100.0)])
        assert not bad.successful and 'visualization_rate_hz' in bad.reason
    finally:
        sim.close()
        sim.destroy_node()
        listener.destroy_node()


def test_the_path_grows_point_by_point_in_every_few_arrays(context):
    sim = SimulatorNode(context=context, namespace='auv', parameter_overrides=[
        Parameter('visualization_rate_hz', value=0.0)])
    sent = []  # (the array as it went out, the trail's points then)
    sim.pub_markers.publish = lambda a: sent.append(
        (deserialize_message(serialize_message(a), MarkerArray), sim._trail.points.copy()))
    try:
        sim._offering = True
        sim._trail = Trail(spacing=0.1, limit=8)
        x0 = sim.plant.x[0]
        for k in range(1, 61):
            sim.plant.k = k
            sim.plant.x[0] = x0 + 0.06 * k  # a point every other tick or so
            sim._on_visualization()
        sim._on_visualization()  # the same step again: nothing new, nothing sent
        assert len(sent) == 60
        with_path = [i for i, (a, _) in enumerate(sent) if any(m.ns == 'path' for m in a.markers)]
        assert with_path == list(range(0, 60, PATH_EVERY))
        assert sim._trail.generation >= 2  # it decimated on the way
        for i in with_path:
            array, points = sent[i]
            (path,) = [m for m in array.markers if m.ns == 'path']
            got = np.array([[q.x, q.y, q.z] for q in path.points]).reshape(-1, 3)
            assert got == pytest.approx(points)
            assert path.header.stamp == array.markers[0].header.stamp
    finally:
        sim.close()
        sim.destroy_node()
