"""Node parameters: declared with descriptors, bad values refused with a reason, live changes.

In-process nodes (rclpy initialised per test on its own context); DDS stays on
loopback in the run's domain (conftest.py).
"""

import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from auv_reconfig.core.blend import LinearBlend
from auv_reconfig.nodes.allocator import AllocatorNode
from auv_reconfig.nodes.controller import ControllerNode
from auv_reconfig.nodes.simulator import SimulatorNode
from auv_reconfig.ros import conversions as cv

pytestmark = pytest.mark.ros


def make(cls, context, **overrides):
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return cls(context=context, namespace='auv', parameter_overrides=params)


def refused(node, name, value):
    """Reason of a refused set, or fail when it was accepted."""
    (result,) = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful, f'{name}={value!r} was accepted'
    return result.reason


def test_controller_refuses_bad_gains_with_a_reason(context):
    node = make(ControllerNode, context)
    try:
        assert 'kp' in refused(node, 'kp', [0.4, 0.4, -1.0, 1.0, 1.0, 0.4])
        assert 'needs 6' in refused(node, 'kd', [1.0, 1.0])
        assert 'finite' in refused(node, 'tracking_point', [0.0, math.nan, 0.0])
        assert 'read-only' in refused(node, 'vehicle_file', 'other.yaml')
        assert list(node.get_parameter('kp').value) == [0.4, 0.4, 0.4, 1.0, 1.0, 0.4]
        (ok,) = node.set_parameters([Parameter('kp', value=[1.0] * 6)])
        assert ok.successful
        assert node.gains.target[:6].tolist() == [1.0] * 6
        desc = node.describe_parameter('blend_time')
        assert desc.description and desc.floating_point_range[0].to_value == 60.0
    finally:
        node.destroy_node()


def test_bad_start_values_fail_in_one_line(context):
    with pytest.raises(ValueError, match=r'^kp: every element must be >= 0\.0'):
        make(ControllerNode, context, kp=[-0.4, 0.4, 0.4, 1.0, 1.0, 0.4])
    with pytest.raises(ValueError, match=r"^vehicle_file: no such file 'nowhere.yaml'"):
        make(AllocatorNode, context, vehicle_file='nowhere.yaml')


def test_simulator_parameters(context):
    node = make(SimulatorNode, context, dt=0.02)
    try:
        assert 'real_time_factor' in refused(node, 'real_time_factor', -1.0)
        assert 'needs 3' in refused(node, 'current', [0.1, 0.2])
        assert 'read-only' in refused(node, 'dt', 0.05)
        (ok,) = node.set_parameters([Parameter('current', value=[0.2, -0.1, 0.0])])
        assert ok.successful
        assert node.plant.v_c.tolist() == [0.2, -0.1, 0.0]
        (ok,) = node.set_parameters([Parameter('real_time_factor', value=math.inf)])
        assert ok.successful and node.rtf == math.inf
    finally:
        node.destroy_node()


def test_new_configuration_clears_the_integral(context):
    """Gains or tracking point changed: w restarts at 0; a new current estimate keeps it."""
    node = make(ControllerNode, context)
    try:
        for name, value, cleared in (('current', [0.1, 0.0, 0.0], False),
                                     ('ki', [0.1] * 6, True),
                                     ('tracking_point', [0.2, 0.0, 0.0], True),
                                     ('kp', [1.0] * 6, True)):
            node.w[:] = [0.1, -0.2, 0.3, 0.0, 0.5, 0.0]
            (ok,) = node.set_parameters([Parameter(name, value=value)])
            assert ok.successful, ok.reason
            assert (not node.w.any()) == cleared, (name, node.w)
    finally:
        node.destroy_node()


def test_fault_injection_service_names_what_is_wrong(context):
    """The simulator's inject_fault: unknown thruster, kind or value refused in one line."""
    from auv_reconfig_interfaces.srv import InjectFault

    node = make(SimulatorNode, context, dt=0.02)

    def call(**fields):
        return node._on_inject(InjectFault.Request(**fields), InjectFault.Response())

    try:
        bad = call(thruster='nope', kind='dead')
        assert not bad.success and "request.thruster: no thruster 'nope'" in bad.message
        assert 'bow_vertical' in bad.message  # the names it has
        bad = call(thruster='bow_vertical', kind='broken')
        assert not bad.success and bad.message.startswith('request.kind: must be one of')
        assert 'clear' in bad.message and "'broken'" in bad.message
        bad = call(thruster='bow_vertical', kind='efficiency', efficiency=1.5)
        assert not bad.success and bad.message.startswith('request.efficiency: ')
        assert '1.5' in bad.message
        assert call(thruster='bow_vertical', kind='efficiency', efficiency=0.5).success
        assert node.plant.health.efficiency[2] == 0.5
        assert call(thruster='bow_vertical', kind='clear').success
        assert node.plant.health.efficiency[2] == 1.0
    finally:
        node.destroy_node()


def test_gain_change_gives_no_jump_in_command(context):
    """A gain and tracking-point change mid-flight moves the wrench gradually (blended)."""
    ctrl = make(ControllerNode, context, blend_time=1.0)
    probe = rclpy.create_node('probe', context=context)
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from auv_reconfig.ros.qos import LOOP_QOS

    wrenches = []
    pub_odom = probe.create_publisher(Odometry, '/auv/odom', LOOP_QOS)
    pub_ref = probe.create_publisher(MultiDOFJointTrajectory, '/auv/reference', LOOP_QOS)
    probe.create_subscription(WrenchStamped, '/auv/wrench_desired',
                              lambda m: wrenches.append(cv.wrench_from_msg(m)), LOOP_QOS)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(ctrl)
    ex.add_node(probe)
    try:
        eta = np.array([0.3, -0.2, 5.1, 0.0, 0.0, 0.1])  # off the reference: gains matter
        ref = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
        deadline = 10.0
        for k in range(80):
            stamp = k * 20_000_000
            if k == 20:
                ctrl.set_parameters([Parameter('kp', value=[2.0] * 6),
                                     Parameter('tracking_point', value=[0.5, 0.0, 0.1])])
            pub_ref.publish(cv.reference_msg(stamp, ref, np.zeros(6), np.zeros(6)))
            pub_odom.publish(cv.odometry_msg(stamp, eta, np.zeros(6)))
            end = time.monotonic() + deadline
            while len(wrenches) <= k and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
            assert len(wrenches) == k + 1, f'no wrench for step {k}'
        w = np.array(wrenches)
        steps = np.abs(np.diff(w, axis=0)).max(axis=1)
        total = np.abs(w[-1] - w[19]).max()
        assert total > 5.0  # the change matters ...
        assert steps.max() < 0.1 * total  # ... but arrives over the 50-step blend
        assert np.allclose(w[70], w[79])  # and is complete after it
    finally:
        ex.shutdown()
        probe.destroy_node()
        ctrl.destroy_node()


def test_linear_blend_is_continuous_through_a_second_change():
    b = LinearBlend([0.0], 1.0)
    b.set([10.0], now=0.0)
    assert b.value(0.5)[0] == pytest.approx(5.0)
    b.set([0.0], now=0.5)  # change mid-blend: starts from the value in effect
    assert b.value(0.5)[0] == pytest.approx(5.0)
    assert b.value(1.0)[0] == pytest.approx(2.5)
    assert b.settled(1.5) and b.value(2.0)[0] == 0.0
