"""Intra-process delivery of the composed loop (``ros.intraprocess``).

Fast tier: the queue alone (publish order, one batch per delivery, unsubscribing),
and the executor wrapper's polls (waiting when nothing is queued, polled at most
every poll period while batches follow each other).
In-process nodes: two suite nodes composed in one context hand a message over as
the same object, with no middleware subscription, while a node of another context
still receives it through the middleware; a node on sim time takes ``/clock`` that
way too; a topic the loop does not cover goes through the middleware as before.
"""

import time

import pytest

from auv_reconfig.ros.intraprocess import IntraProcess


class _Node:
    """What IntraProcess asks of a node: its name resolution."""

    def resolve_topic_name(self, topic):
        return topic if topic.startswith('/') else f'/auv/{topic}'


def test_messages_are_delivered_in_publish_order_one_batch_at_a_time():
    bus = IntraProcess(['odom', 'wrench'])
    a, b = _Node(), _Node()
    got = []

    def on_odom(msg):
        got.append(('b odom', msg))
        bus.publish('/auv/wrench', msg + 1)  # published while delivering: the next batch

    bus.subscribe(b, bus.covers(b, 'odom'), on_odom)
    bus.subscribe(a, bus.covers(a, 'odom'), lambda m: got.append(('a odom', m)))
    bus.subscribe(a, bus.covers(a, 'wrench'), lambda m: got.append(('a wrench', m)))
    assert bus.covers(a, 'reference') is None
    assert not bus.pending
    bus.deliver()  # nothing queued: returns at once
    bus.publish('/auv/odom', 1)
    bus.publish('/auv/odom', 10)
    bus.publish('/auv/other', 5)  # nobody subscribed: nothing queued
    bus.deliver()
    assert got == [('b odom', 1), ('a odom', 1), ('b odom', 10), ('a odom', 10)]
    assert bus.pending
    bus.deliver()
    assert got[4:] == [('a wrench', 2), ('a wrench', 11)]
    assert not bus.pending


def test_an_unsubscribed_or_closed_node_gets_nothing_more():
    bus = IntraProcess(['odom'])
    a, b = _Node(), _Node()
    got = []
    sub = bus.subscribe(a, '/auv/odom', lambda m: got.append(('a', m)))
    bus.subscribe(b, '/auv/odom', lambda m: got.append(('b', m)))
    bus.publish('/auv/odom', 1)
    bus.unsubscribe(sub)  # what was queued for it is dropped too
    bus.unsubscribe(sub)
    bus.deliver()
    assert got == [('b', 1)]
    bus.close(b)
    bus.publish('/auv/odom', 2)
    bus.deliver()
    assert got == [('b', 1)] and not bus.pending


class _Executor:
    """The timeouts ``spin_once`` is called with."""

    def __init__(self):
        self.calls = []

    def spin_once(self, timeout_sec=None):
        self.calls.append(timeout_sec)


def test_the_executor_waits_when_nothing_is_queued_and_is_polled_at_most_every_period():
    from auv_reconfig.ros.intraprocess import Executor

    bus = IntraProcess(['odom'])
    node = _Node()
    got = []

    def ring(msg):  # every message queues the next one, as the loop's ring does
        got.append(msg)
        if msg < 50:
            bus.publish('/auv/odom', msg + 1)

    bus.subscribe(node, '/auv/odom', ring)
    inner = _Executor()
    executor = Executor(inner, bus, poll_period=0.05)
    executor.spin_once(timeout_sec=0.1)  # nothing queued: one wait
    assert inner.calls == [0.1] and got == []
    bus.publish('/auv/odom', 0)
    start = time.monotonic()
    while len(got) < 51:
        executor.spin_once(timeout_sec=0.1)
    elapsed = time.monotonic() - start
    assert got == list(range(51))
    # 51 batches, each with a message queued, so no wait; polled once per period.
    assert all(t == 0.0 for t in inner.calls[1:])
    assert len(inner.calls) - 1 <= 1 + elapsed / 0.05
    time.sleep(0.06)
    bus.publish('/auv/odom', 50)
    executor.spin_once(timeout_sec=0.1)  # a period since the last poll: polled again
    assert inner.calls[-1] == 0.0 and len(got) == 52


@pytest.mark.ros
def test_composed_nodes_hand_messages_over_and_the_middleware_still_carries_them(context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from auv_reconfig.ros import intraprocess
    from auv_reconfig.ros.node import SuiteNode
    from auv_reconfig.ros.qos import LOOP_QOS

    bus = intraprocess.compose(context, ['/clock', 'chatter'])
    source = SuiteNode('source', sim_time=False, context=context, namespace='auv')
    taker = SuiteNode('taker', context=context, namespace='auv')  # on sim time
    clock_pub = source.create_publisher(Clock, '/clock', LOOP_QOS)
    chatter = source.create_publisher(String, 'chatter', LOOP_QOS)
    other = source.create_publisher(String, 'other', LOOP_QOS)
    got, got_other = [], []
    taker.create_subscription(String, 'chatter', got.append, LOOP_QOS)
    taker.create_subscription(String, 'other', got_other.append, LOOP_QOS)
    # The covered topics have no middleware subscription in the composed process (the
    # time source's /clock included); the other topic has its own.
    assert sorted(s.topic_name for s in taker.subscriptions) == ['/auv/other']

    outside_ctx = rclpy.Context()
    rclpy.init(context=outside_ctx)
    try:
        outside = rclpy.create_node('outside', context=outside_ctx, namespace='auv')
        heard = []
        outside.create_subscription(String, 'chatter', heard.append, LOOP_QOS)
        outside_exec = SingleThreadedExecutor(context=outside_ctx)
        outside_exec.add_node(outside)
        executor = intraprocess.Executor(SingleThreadedExecutor(context=context), bus)
        executor.add_node(source)
        executor.add_node(taker)
        end = time.monotonic() + 10.0
        while chatter.get_subscription_count() < 1 or other.get_subscription_count() < 1:
            assert time.monotonic() < end, 'the outside node and the taker never matched'
            executor.spin_once(timeout_sec=0.05)
            outside_exec.spin_once(timeout_sec=0.05)
        sent = String(data='one')
        chatter.publish(sent)
        other.publish(String(data='two'))
        clock_pub.publish(Clock(clock=rclpy.time.Time(seconds=12.5).to_msg()))
        end = time.monotonic() + 10.0
        while not (got and got_other and heard):
            assert time.monotonic() < end, (got, got_other, heard)
            executor.spin_once(timeout_sec=0.05)
            outside_exec.spin_once(timeout_sec=0.05)
        executor.spin_once(timeout_sec=0.0)
        assert got == [sent] and got[0] is sent  # handed over, not serialised
        assert [m.data for m in heard] == ['one'] and [m.data for m in got_other] == ['two']
        assert taker.get_clock().now().nanoseconds == 12_500_000_000
        assert source.published == {'/auv/chatter': 1, '/auv/other': 1, '/clock': 1}
        taker.close()
        chatter.publish(String(data='three'))
        executor.spin_once(timeout_sec=0.0)
        assert got == [sent] and not bus.pending
    finally:
        source.close()
        for node in (source, taker):
            node.destroy_node()
        outside.destroy_node()
        rclpy.try_shutdown(context=outside_ctx)
