"""Intra-process delivery of the composed loop (``ros.intraprocess``).

Fast tier: the queue alone (publish order, one batch per delivery, unsubscribing),
and the executor wrapper's polls (waiting when nothing is queued, polled at most
every poll period while batches follow each other).
In-process nodes: two suite nodes composed in one context hand a message over as
the same object, with no middleware subscription, while a node of another context
still receives it through the middleware; a node on sim time takes ``/clock`` that
way too; a topic the loop does not cover goes through the middleware as before.
Batches for the recorder: what is kept while a batch subscription is matched, when
a batch goes (nothing else queued, old enough, full), what it holds, and that a
node's close sends the last one; in-process, a batched recorder writes each
message of a composed loop's batches to its own topic, byte for byte, with no
subscription of its own on those topics.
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


class _BatchPublisher:
    """What the bus asks of the RecordBatch publisher: its matches, its messages."""

    def __init__(self, subscribers=1):
        self.subscribers = subscribers
        self.sent = []
        self.topic_name = '/auv/record_batch'

    def get_subscription_count(self):
        return self.subscribers

    def publish(self, msg):
        self.sent.append(msg)


def test_a_batch_holds_each_kept_message_and_goes_when_due():
    from auv_reconfig.ros import intraprocess

    bus = IntraProcess(['odom'], batched=['odom', '/clock'])
    node = _Node()
    assert bus.batches(node, 'odom') == '/auv/odom' and bus.batches(node, 'wrench') is None
    assert not bus.recording()  # no batch publisher yet
    pub = bus.batch_publisher = _BatchPublisher(subscribers=0)
    assert not bus.recording()  # nobody takes batches: messages go as they are
    pub.subscribers = 1
    assert bus.recording()
    assert not bus.flush_due()  # nothing kept
    bus.record('/auv/odom', 'nav_msgs/msg/Odometry', b'abc')
    bus.record('/clock', 'rosgraph_msgs/msg/Clock', b'')
    bus.record('/auv/odom', 'nav_msgs/msg/Odometry', b'defg')
    bus.subscribe(node, '/auv/odom', lambda m: None)
    bus.publish('/auv/odom', 1)  # the loop is still busy: the batch waits
    assert not bus.flush_due()
    time.sleep(intraprocess.RECORD_PERIOD)
    assert bus.flush_due()  # old enough
    bus.deliver()
    bus.flush()
    (msg,) = pub.sent
    assert list(msg.topics) == ['/auv/odom', '/clock', '/auv/odom']
    assert list(msg.types) == ['nav_msgs/msg/Odometry', 'rosgraph_msgs/msg/Clock',
                               'nav_msgs/msg/Odometry']
    assert list(msg.ends) == [3, 3, 7] and msg.data.tobytes() == b'abcdefg'
    assert len(msg.stamps) == 3 and list(msg.stamps) == sorted(msg.stamps)
    assert abs(msg.stamps[0] - time.time_ns()) < 5e9
    bus.flush()  # nothing kept: nothing sent
    assert len(pub.sent) == 1
    bus.record('/auv/odom', 'nav_msgs/msg/Odometry', b'x')
    assert bus.flush_due()  # nothing else queued: at once
    for _ in range(intraprocess.RECORD_LIMIT):
        bus.record('/auv/odom', 'nav_msgs/msg/Odometry', b'x')
    bus.publish('/auv/odom', 2)
    assert bus.flush_due()  # full, though young and the loop busy


def test_the_executor_sends_a_batch_once_the_loop_is_idle():
    from auv_reconfig.ros.intraprocess import Executor

    bus = IntraProcess(['odom'], batched=['odom'])
    pub = bus.batch_publisher = _BatchPublisher()
    node = _Node()
    bus.subscribe(node, '/auv/odom', lambda m: bus.record('/auv/odom', 'x/msg/Y', b'z'))
    executor = Executor(_Executor(), bus)
    bus.publish('/auv/odom', 1)
    executor.spin_once(timeout_sec=0.1)
    assert len(pub.sent) == 1 and list(pub.sent[0].ends) == [1]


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


def test_a_batch_that_does_not_split_is_named_by_its_field():
    from auv_reconfig.nodes.recorder import batch_problem
    from auv_reconfig_interfaces.msg import RecordBatch

    def batch(**fields):
        base = dict(topics=['/a', '/b'], types=['x/msg/Y'] * 2, stamps=[1, 2], ends=[2, 5],
                    data=b'abcde')
        return RecordBatch(**{**base, **fields})

    assert batch_problem(batch()) is None
    assert batch_problem(batch(types=['x/msg/Y'])) == 'types has 1 entries, topics 2'
    assert batch_problem(batch(stamps=[1, 2, 3])) == 'stamps has 3 entries, topics 2'
    assert batch_problem(batch(ends=[3, 2])) == 'ends[1] = 2 is before ends[0] = 3'
    assert batch_problem(batch(ends=[2, 4])) == 'ends[-1] = 4 but data has 5 bytes'


@pytest.mark.ros
def test_a_batched_recorder_writes_the_loops_batches_to_their_own_topics(context, tmp_path):
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from auv_reconfig.graph import names
    from auv_reconfig.nodes.recorder import Recorder
    from auv_reconfig.recording import BagReader
    from auv_reconfig.ros import intraprocess
    from auv_reconfig.ros.node import SuiteNode
    from auv_reconfig.ros.qos import BATCH_QOS, LOOP_QOS

    bus = intraprocess.compose(context, [names.ODOM], batched=[names.ODOM])
    source = SuiteNode('source', sim_time=False, context=context, namespace='auv')
    odom = source.create_publisher(Odometry, names.ODOM, LOOP_QOS)
    other = source.create_publisher(String, 'other', LOOP_QOS)
    batch = bus.attach_recorder(source, names.RECORD_BATCH, BATCH_QOS)
    assert odom.batched and not other.batched
    assert source.recorder_ends((odom, other)) == (odom, other)  # no batched recorder yet
    rec_ctx = rclpy.Context()
    rclpy.init(context=rec_ctx)
    recorder = None
    try:
        recorder = Recorder(context=rec_ctx, namespace='auv', parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'bag')),
            Parameter('batched', value=True), Parameter('fsync', value=False),
            Parameter('topics', value=[f'{names.ODOM}:nav_msgs/msg/Odometry',
                                       'other:std_msgs/msg/String'])])
        # The batched topic has no subscription of its own; the other topic has.
        assert sorted(s.topic_name for s in recorder.subscriptions) == [
            '/auv/other', '/auv/record_batch']
        executor = intraprocess.Executor(SingleThreadedExecutor(context=context), bus)
        executor.add_node(source)
        rec_exec = SingleThreadedExecutor(context=rec_ctx)
        rec_exec.add_node(recorder)
        end = time.monotonic() + 10.0
        while not (source.heard_by(names.RECORDER, source.recorder_ends((odom, other)))
                   and bus.recording()):
            assert time.monotonic() < end, 'the recorder never matched the batches'
            executor.spin_once(timeout_sec=0.02)
            rec_exec.spin_once(timeout_sec=0.02)
        assert source.recorder_ends((odom, other)) == (other, batch)
        sent = []
        for i in range(3):
            msg = Odometry()
            msg.pose.pose.position.x = float(i)
            msg.child_frame_id = f'step {i}'
            odom.publish(msg)
            sent.append(serialize_message(msg))
        other.publish(String(data='direct'))
        executor.spin_once(timeout_sec=0.0)  # nothing else queued: the batch goes
        end = time.monotonic() + 10.0
        while recorder.bag.counts().get('/auv/odom', 0) < 3 or not recorder.bag.counts().get(
                '/auv/other'):
            assert time.monotonic() < end, recorder.bag.counts()
            rec_exec.spin_once(timeout_sec=0.02)
        recorder._discover()  # the status: the batched topic matched through the batches
        rows, ready = recorder._status
        assert ('/auv/odom', 1, 1) in rows and ready
        assert source.published == {'/auv/odom': 3, '/auv/other': 1}
        recorder.close()
        reader = BagReader(tmp_path / 'bag')
        got = [m for m in reader.messages() if m.topic == '/auv/odom']
        assert [bytes(m.data) for m in got] == sent
        # Published when the loop published it, logged when the recorder took it.
        assert all(0 <= m.log_time - m.publish_time < 5e9 for m in got)
        assert len({m.publish_time for m in got}) == 3
        assert reader.topics['/auv/odom'].type == 'nav_msgs/msg/Odometry'
        assert 'reliable' in reader.topics['/auv/odom'].offered_qos_profiles.lower()
        assert '/auv/record_batch' not in reader.topics
    finally:
        source.close()
        source.destroy_node()
        if recorder is not None:
            recorder.close()
            recorder.destroy_node()
        rclpy.try_shutdown(context=rec_ctx)


@pytest.mark.ros
def test_record_all_leaves_the_batches_out_of_the_bag(context, tmp_path):
    """The batch topic is transport: a recorder that records every topic does not take it."""
    from rclpy.parameter import Parameter

    from auv_reconfig.graph import names
    from auv_reconfig.nodes.recorder import Recorder
    from auv_reconfig.ros.qos import BATCH_QOS
    from auv_reconfig_interfaces.msg import RecordBatch

    source = rclpy_node(context, 'source')
    source.create_publisher(RecordBatch, names.RECORD_BATCH, BATCH_QOS)
    recorder = Recorder(context=context, namespace='auv', parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')), Parameter('record_all', value=True),
        Parameter('fsync', value=False), Parameter('topics', value=['other'])])
    try:
        end = time.monotonic() + 10.0
        while '/auv/record_batch' not in dict(recorder.get_topic_names_and_types()):
            assert time.monotonic() < end, 'the batch topic never showed in the graph'
            time.sleep(0.05)
        recorder._discover()
        assert '/auv/record_batch' not in [s.topic_name for s in recorder.subscriptions]
    finally:
        recorder.close()
        for node in (recorder, source):
            node.destroy_node()


def rclpy_node(context, name):
    """A plain rclpy node in namespace ``auv``."""
    import rclpy

    return rclpy.create_node(name, context=context, namespace='auv')
