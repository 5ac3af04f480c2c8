"""Intra-process delivery for composed nodes: the loop's messages handed over, not serialised.

What rclcpp's intra-process communication does for C++ components, which rclpy
does not offer: in a process that composes several suite nodes (``nodes/loop.py``),
a message one of them publishes on a topic another of them takes
(``graph.names.INTRA_PROCESS``: the per-step ring and its low-rate companions)
is handed to the taker's callback as the same Python object, queued in publish
order and delivered by the spin loop between executor callbacks, as the
middleware would deliver it, only without serialising, writing, waking, taking
and deserialising it (``bench/bench_loop.py``'s composed way). Every message is
still published on the middleware too, for the recorder and any other process
(RViz, Foxglove, ``ros2 topic echo``); in the composed process those topics have
no middleware subscription, so an outside publisher on one of them is not heard
by the loop (the loop's own nodes are their only publishers).

A message is delivered to every callback subscribed when it was published; a
callback must not change the message (all the suite's callbacks only read).

For a batched recorder (its ``batched`` parameter) the loop's per-step topics
(``graph.names.RECORD_BATCHED``) go to it in batches: each message is serialised
once as it is published, its bytes are published on its topic (no second
conversion) and kept, and every ``RECORD_PERIOD`` s, or once nothing else is
queued, what was kept goes out as one ``RecordBatch`` on ``record_batch``. Nine
writes to the recorder's readers per control step become one per batch, and the
recorder takes one message in place of nine (``bench/bench_loop.py``). Only while
a subscription of the batch topic is matched: otherwise each message is published
as it is and the recorder, if any, takes it from its topic. A node's ``close``
sends what is kept first, so the bag still ends with the last step; a process
killed with SIGKILL loses the batch it was filling (``RECORD_PERIOD`` s at most).
"""

import math
import time
import weakref
from array import array
from collections import deque

from rclpy.node import Node

from auv_reconfig_interfaces.msg import RecordBatch

# s: while messages are queued, the executor itself is polled at most this often. A poll
# costs tens of microseconds even with nothing ready, and the loop queues a batch several
# times per control step; its timers, services and other topics wait 2 ms at most.
POLL_PERIOD = 0.002
# s: the longest a message waits in the process before its batch goes to the recorder.
RECORD_PERIOD = 0.01
# The most messages one batch carries (about a hundred control steps).
RECORD_LIMIT = 1000

_BUSES = weakref.WeakKeyDictionary()  # rclpy context -> its process's IntraProcess


class IntraProcess:
    """The topics delivered within the process, their subscriptions and the queue.

    Parameters
    ----------
    topics : iterable of str
        Topic names as the nodes name them (relative or absolute); each node
        resolves them in its own namespace and remappings.
    """

    def __init__(self, topics, batched=()):
        self.topics = frozenset(topics)
        self.batched = frozenset(batched)
        self._subscriptions = {}  # fully qualified topic -> [Local]
        self._queue = deque()
        self.batch_publisher = None  # the RecordBatch publisher (``attach_recorder``)
        self._batch = _Batch()

    def covers(self, node, topic):
        """The fully qualified name of ``topic`` if ``node`` delivers it here, else None."""
        if topic not in self.topics:
            return None
        return node.resolve_topic_name(topic)

    def subscribe(self, node, topic, callback):
        """Deliver what is published on the fully qualified ``topic`` to ``callback``."""
        sub = Local(node, topic, callback)
        self._subscriptions.setdefault(topic, []).append(sub)
        return sub

    def unsubscribe(self, sub):
        """Stop delivering to ``sub`` (idempotent); what is queued for it is dropped."""
        subs = self._subscriptions.get(sub.topic_name, [])
        if sub in subs:
            subs.remove(sub)
        sub.active = False

    def close(self, node):
        """Stop delivering to every subscription of ``node``."""
        for subs in self._subscriptions.values():
            for sub in [s for s in subs if s.node is node]:
                self.unsubscribe(sub)

    def publish(self, topic, msg):
        """Queue ``msg`` for every subscription of the fully qualified ``topic``."""
        for sub in self._subscriptions.get(topic, ()):
            self._queue.append((sub, msg))

    def attach_recorder(self, node, topic, qos):
        """Create the ``RecordBatch`` publisher on ``node`` (not counted: it is transport)."""
        # rclpy's own create_publisher: SuiteNode's would count (and wrap) it.
        self.batch_publisher = Node.create_publisher(node, RecordBatch, topic, qos)
        return self.batch_publisher

    def batches(self, node, topic):
        """The fully qualified ``topic`` if its messages may go in batches here, else None."""
        if topic not in self.batched:
            return None
        return node.resolve_topic_name(topic)

    def recording(self):
        """Whether a batch subscription (a batched recorder) is matched now."""
        pub = self.batch_publisher
        return pub is not None and pub.get_subscription_count() > 0

    def record(self, topic, type_name, data):
        """Keep the serialised message ``data`` (bytes) of ``topic`` for the next batch."""
        self._batch.add(topic, type_name, data)

    def flush_due(self):
        """Whether the kept messages should go now (old enough, many, or nothing queued)."""
        batch = self._batch
        return bool(batch.topics) and (
            not self._queue or len(batch.topics) >= RECORD_LIMIT
            or time.monotonic() - batch.since >= RECORD_PERIOD)

    def flush(self):
        """Publish what is kept as one ``RecordBatch`` (nothing when nothing is)."""
        if not self._batch.topics:
            return
        batch, self._batch = self._batch, _Batch()
        self.batch_publisher.publish(batch.message())

    @property
    def pending(self):
        """Whether a message waits to be delivered."""
        return bool(self._queue)

    def deliver(self):
        """Deliver what was queued before this call (what it publishes waits for the next).

        Returns at once when the queue is empty; one batch at a time lets the
        executor's own callbacks (timers, services, other topics) run between them.
        """
        for _ in range(len(self._queue)):
            sub, msg = self._queue.popleft()
            if sub.active:
                sub.callback(msg)


class _Batch:
    """The serialised messages kept for one ``RecordBatch``."""

    def __init__(self):
        self.topics = []
        self.types = []
        self.stamps = array('q')
        self.ends = array('I')
        self.chunks = []
        self.size = 0
        self.since = 0.0  # monotonic time of the first message

    def add(self, topic, type_name, data):
        if not self.topics:
            self.since = time.monotonic()
        self.topics.append(topic)
        self.types.append(type_name)
        self.stamps.append(time.time_ns())
        self.size += len(data)
        self.ends.append(self.size)
        self.chunks.append(data)

    def message(self):
        msg = RecordBatch(topics=self.topics, types=self.types)
        msg.stamps = self.stamps
        msg.ends = self.ends
        msg.data = array('B', b''.join(self.chunks))
        return msg


class Local:
    """An intra-process subscription: what ``create_subscription`` returns for such a topic."""

    def __init__(self, node, topic_name, callback):
        self.node = node
        self.topic_name = topic_name
        self.callback = callback
        self.active = True


class Executor:
    """An executor whose ``spin_once`` also delivers the process's intra-process messages.

    Every other attribute is the wrapped executor's. With a message queued, the
    executor is only polled (no wait), and at most every ``poll_period`` s, before
    the queue's batch is delivered.
    """

    def __init__(self, executor, bus, poll_period=POLL_PERIOD):
        self._executor = executor
        self._bus = bus
        self._poll_period = poll_period
        self._polled = -math.inf  # monotonic time of the last poll or wait

    def spin_once(self, timeout_sec=None):
        """Run one ready executor callback (waiting ``timeout_sec`` at most), then a batch."""
        if not self._bus.pending:
            self._executor.spin_once(timeout_sec=timeout_sec)
            self._polled = time.monotonic()
        else:
            now = time.monotonic()
            if now - self._polled >= self._poll_period:
                self._polled = now
                self._executor.spin_once(timeout_sec=0.0)
        self._bus.deliver()
        if self._bus.flush_due():
            self._bus.flush()

    def __getattr__(self, name):
        return getattr(self._executor, name)


def compose(context, topics, batched=()):
    """Deliver ``topics`` within the process of ``context`` (before its nodes are built).

    ``batched``: the topics whose messages may go to a batched recorder in batches.
    """
    bus = IntraProcess(topics, batched)
    _BUSES[context] = bus
    return bus


def bus_of(context):
    """The ``IntraProcess`` of ``context``, or None when its nodes are not composed."""
    return _BUSES.get(context)
