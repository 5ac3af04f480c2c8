"""The simulator's lockstep watchdog in-process: a late command is missed, a queued one is not.

The simulator alone, its callbacks called directly (no executor, so the order of
events is the test's): a command that arrived in time but is still queued behind
an overdue watchdog tick (this process was held up) must be taken, not counted as
missed; a command that is still missing at a second look, a watchdog period
later, is a missed step, taken with the last command. The slowest command's sim
time goes to the loop statistics.
"""

import time

import numpy as np
import pytest
from rclpy.parameter import Parameter

from auv_reconfig.nodes.simulator import SimulatorNode
from auv_reconfig.ros import conversions as cv

pytestmark = pytest.mark.ros


@pytest.fixture
def sim(context):
    node = SimulatorNode(context=context, namespace='auv', parameter_overrides=[
        Parameter('command_timeout', value=0.2), Parameter('real_time_factor', value=0.0),
        Parameter('visualization_rate_hz', value=0.0)])
    yield node
    node.close()
    node.destroy_node()


def _command(sim, thrust):
    return cv.thrust_command_msg(sim._stamp(), sim.names, np.full(sim.plant.n, thrust))


def _overdue(sim):
    """Pretend the step went out longer ago than the command timeout."""
    sim._sent_at = time.monotonic() - 2 * sim.timeout


def test_a_command_queued_behind_the_watchdog_is_taken_not_missed(sim):
    sim._on_command(_command(sim, 0.0))  # closes the loop: step 1 is out
    assert sim.stats.steps == 1
    _overdue(sim)
    sim._on_watchdog()  # first look: the command may be queued right behind
    sim._on_watchdog()  # a backlog tick run back to back is no second look
    assert (sim.stats.steps, sim.stats.missed) == (1, 0)
    sim._on_command(_command(sim, 1.0))
    assert (sim.stats.steps, sim.stats.missed) == (2, 0)
    np.testing.assert_array_equal(sim._last_command, np.ones(sim.plant.n))


def test_a_command_still_missing_a_period_later_is_a_missed_step(sim):
    sim._on_command(_command(sim, 2.0))
    stamp = sim._stamp()
    _overdue(sim)
    sim._on_watchdog()
    time.sleep(sim._watch_period)
    sim._on_watchdog()
    assert (sim.stats.steps, sim.stats.missed) == (2, 1)
    assert sim._stamp() == stamp + sim.dt_ns  # stepped with the last command
    # The late command for the missed step is dropped; the next step's is taken.
    late = cv.thrust_command_msg(stamp, sim.names, np.zeros(sim.plant.n))
    sim._on_command(late)
    assert sim.stats.steps == 2
    sim._on_command(_command(sim, 3.0))
    assert (sim.stats.steps, sim.stats.missed) == (3, 1)


def test_the_slowest_commands_sim_time_is_in_the_statistics(sim):
    sim._on_command(_command(sim, 0.0))
    sim._on_command(_command(sim, 0.0))
    slow_at = sim.plant.time
    sim._sent_at -= 0.1
    sim._on_command(_command(sim, 0.0))
    sim._on_command(_command(sim, 0.0))
    latency = sim.stats.summary()['latency']
    assert latency['max_at_s'] == pytest.approx(slow_at)
    assert latency['max_ms'] >= 100.0


def test_the_first_step_waits_until_the_simulators_writers_matched_the_recorder(context):
    """The recorder's status (its readers matched) is not enough: the writers' side too.

    Discovery matches the two ends apart; a step offered before the simulator's
    writers matched the recorder's readers is missing from the bag (one /clock,
    /odom and /thruster_state short at t = 0). An echo whose QoS can never match
    (transient local on a volatile topic) is not waited for.
    """
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray

    from auv_reconfig.ros.qos import LOOP_QOS, VISUAL_QOS
    from auv_reconfig_interfaces.msg import RecorderStatus

    sim = SimulatorNode(context=context, namespace='auv', parameter_overrides=[
        Parameter('wait_for_recorder', value=True), Parameter('real_time_factor', value=0.0),
        Parameter('visualization_rate_hz', value=0.0)])
    others = []
    try:
        mine = ['/clock', '/auv/odom', '/auv/thruster_state', '/auv/visualization']
        status = RecorderStatus(topics=mine, matched_publishers=[1] * 4)
        sim._on_recorder(status)  # says matched, but no recorder is in the graph yet
        sim._on_watchdog()
        assert not sim._offering and not sim.published
        echo = Node('echo', namespace='auv', context=context)
        echo.create_subscription(Odometry, 'odom', lambda _m: None, QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        recorder = Node('recorder', namespace='auv', context=context)
        others += [echo, recorder]
        for cls, topic, qos in ((Clock, '/clock', LOOP_QOS), (Odometry, 'odom', LOOP_QOS),
                                (JointState, 'thruster_state', LOOP_QOS),
                                (MarkerArray, 'visualization', VISUAL_QOS)):
            recorder.create_subscription(cls, topic, lambda _m: None, qos)
        end = time.monotonic() + 10.0
        while not sim._offering and time.monotonic() < end:
            sim._on_watchdog()  # what its timer does while nothing is offered
            time.sleep(0.01)
        assert sim._offering
        assert sim.pub_odom.get_subscription_count() == 1  # the echo never matches
        assert sim.published['/auv/odom'] == sim.published['/clock'] == 1
    finally:
        for node in others:
            node.destroy_node()
        sim.close()
        sim.destroy_node()
