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
"""

import math
import time
import weakref
from collections import deque

# s: while messages are queued, the executor itself is polled at most this often. A poll
# costs tens of microseconds even with nothing ready, and the loop queues a batch several
# times per control step; its timers, services and other topics wait 2 ms at most.
POLL_PERIOD = 0.002

_BUSES = weakref.WeakKeyDictionary()  # rclpy context -> its process's IntraProcess


class IntraProcess:
    """The topics delivered within the process, their subscriptions and the queue.

    Parameters
    ----------
    topics : iterable of str
        Topic names as the nodes name them (relative or absolute); each node
        resolves them in its own namespace and remappings.
    """

    def __init__(self, topics):
        self.topics = frozenset(topics)
        self._subscriptions = {}  # fully qualified topic -> [Local]
        self._queue = deque()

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

    def __getattr__(self, name):
        return getattr(self._executor, name)


def compose(context, topics):
    """Deliver ``topics`` within the process of ``context`` (before its nodes are built)."""
    bus = IntraProcess(topics)
    _BUSES[context] = bus
    return bus


def bus_of(context):
    """The ``IntraProcess`` of ``context``, or None when its nodes are not composed."""
    return _BUSES.get(context)
