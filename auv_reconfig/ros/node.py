"""The base of every suite node: sim time by default, publications counted, a clean close.

* Time: the simulator publishes ``/clock``; every other node runs on it.
  ``use_sim_time`` is therefore true unless a parameter file or the command
  line says otherwise (the simulator, which owns time, sets it false).
* Counting: every publisher counts what it sent, per topic (``published``);
  with the ``counts_file`` parameter set the counts are written there as JSON
  when the node closes, so a test (or a user) can compare them with a bag. A
  publisher's first message waits (0.5 s at most) until its writer matched every
  subscription the graph shows: discovery matches a topic's two ends apart, and a
  reader its writer has not matched yet would miss the message.
* Composed: in a process that composes several nodes (``nodes/loop.py``), a
  subscription to a topic the process hands over itself (``ros.intraprocess``)
  is an intra-process one, and each message published on it goes to those
  subscriptions as well as to the middleware; the per-step topics go to a
  batched recorder in batches (``recorder_ends`` names what it hears).
* Closing: ``close()`` cancels timers and destroys subscriptions and services
  before the context goes down, so no callback runs on a dying context, then
  waits (0.5 s at most in all) until every subscriber acknowledged what this node
  published: a message sent just before exit still reaches the recorder.
* Futures: ``when_done(future, callback)`` is the only way a node reacts to a
  service answer. rclpy runs a future's done callbacks as executor *tasks*, and
  under rclpy 7.1.6's EventsExecutor a task that raises kills the process with
  SIGSEGV when the executor has exactly one node (it reads a null handle to pick
  a logger: ros2/rclpy#1641, fixed by #1718 after 7.1.6). ``when_done`` keeps the
  exception instead (``callback_error``) and ``ros.runner.run`` raises it from its
  spin loop, so a bug in a callback ends the node as under any executor: its
  traceback in the log, exit status 1.
"""

import json
import time
from collections import Counter

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSCompatibility, qos_check_compatible
from rclpy.serialization import serialize_message

from auv_reconfig.core.files import write_atomic
from auv_reconfig.ros import intraprocess
from auv_reconfig.ros.params import name_undeclared, overrides

ACK_WAIT = 0.5  # s a closing node waits for its subscribers to acknowledge its messages
# s a publisher's first message waits for its writer to match the subscriptions in the graph
MATCH_WAIT = 0.5


class _CountingPublisher:
    """A publisher that counts what it publishes (every other attribute is the publisher's).

    With ``bus`` (an ``IntraProcess`` that delivers its topic) each message also
    goes to the process's own subscriptions of the topic, without serialisation;
    with ``batch`` (the ``IntraProcess`` whose batches carry its topic), while a
    batched recorder listens, it is serialised once, its bytes published and kept
    for the recorder's next batch (``ros.intraprocess``).
    The first message waits (``MATCH_WAIT`` s at most) until the writer matched
    every subscription ``node`` sees in the graph (``SuiteNode.wait_matched``).
    """

    def __init__(self, publisher, counts, node, bus=None, batch=None):
        self._publisher = publisher
        self._counts = counts
        self._topic = publisher.topic_name
        self._bus = bus
        self._batch_bus = batch
        if batch is not None:  # the type a batch names: pkg/msg/Type
            cls = publisher.msg_type
            self._type = f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"
        self._node = node  # None once the first message went

    def publish(self, msg):
        """Publish ``msg`` and count it."""
        if self._node is not None:
            node, self._node = self._node, None
            node.wait_matched(self._publisher, MATCH_WAIT)
        batch = self._batch_bus
        if batch is not None and batch.recording():
            data = serialize_message(msg)
            self._publisher.publish(data)
            batch.record(self._topic, self._type, data)
        else:
            self._publisher.publish(msg)
        self._counts[self._topic] += 1
        if self._bus is not None:
            self._bus.publish(self._topic, msg)

    @property
    def batched(self):
        """Whether its messages may go to a batched recorder in the process's batches."""
        return self._batch_bus is not None

    def __getattr__(self, name):
        return getattr(self._publisher, name)


class SuiteNode(Node):
    """A node of the suite (see module docstring). ``sim_time`` is the default of use_sim_time."""

    def __init__(self, name, sim_time=True, **kwargs):
        self.published = Counter()
        super().__init__(name, **kwargs)  # (its own /parameter_events publisher is not counted)
        if 'use_sim_time' not in overrides(self) and sim_time != self.get_parameter(
                'use_sim_time').value:
            self.set_parameters([Parameter('use_sim_time', value=sim_time)])
        self.declare_parameter('counts_file', '', ParameterDescriptor(
            description='JSON file for the number of messages this node published per topic '
            '(written when it closes; empty: none)', read_only=True))
        self._suite_closed = False
        self._counting = True
        self.callback_error = None  # the first exception a when_done callback raised
        name_undeclared(self)

    def when_done(self, future, callback):
        """Call ``callback(future)`` once ``future`` is done, never raising into the executor.

        Parameters
        ----------
        future : rclpy.task.Future
            E.g. what ``Client.call_async`` returned.
        callback : callable
            Takes the future. An exception it raises is kept in ``callback_error``
            (the first one) for the spin loop to raise, and the callbacks after it
            are not run (see the module docstring).
        """
        def guarded(done):
            if self.callback_error is not None:
                return
            try:
                callback(done)
            except Exception as exc:  # noqa: BLE001 - raised again by the spin loop
                self.callback_error = exc

        future.add_done_callback(guarded)

    def rate_timer(self, timer, rate_hz, callback):
        """Replace ``timer`` (or None) by a wall-clock timer at ``rate_hz``; None at 0 Hz.

        Wall clock (steady): a timer on sim time would wait on a /clock that a paused
        or stuck loop no longer advances.
        """
        if timer is not None:
            timer.cancel()
            self.destroy_timer(timer)
        if rate_hz <= 0.0:
            return None
        return self.create_timer(1.0 / rate_hz, callback,
                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    def heard_by(self, node_name, publishers):
        """Whether ``node_name`` (in this node's namespace) hears all of ``publishers``.

        Discovery matches the two ends of a topic separately: a subscriber that
        reports a publisher matched may not be matched by that publisher's writer
        yet, and what the writer sends meanwhile never reaches it. True when, for
        each publisher, the graph shows a subscription of ``node_name`` and the
        writer has matched every subscription in the graph whose QoS is compatible
        with its own (an incompatible one, such as a transient-local echo of a
        volatile topic, is never matched and is not waited for).
        """
        namespace = self.get_namespace()
        for pub in publishers:
            subs = self.get_subscriptions_info_by_topic(pub.topic_name)
            if not any(s.node_name == node_name and s.node_namespace == namespace
                       for s in subs) or self.unmatched(pub, subs):
                return False
        return True

    def recorder_ends(self, publishers):
        """The writers a recorder takes ``publishers``' messages from.

        Each publisher itself, except in a composed process whose batch topic has a
        subscription in the graph (a batched recorder): for the per-step topics it
        is the process's ``RecordBatch`` publisher (``ros.intraprocess``).
        """
        bus = intraprocess.bus_of(self.context)
        batch = None if bus is None else bus.batch_publisher
        if batch is None or not self.count_subscribers(batch.topic_name):
            return tuple(publishers)
        ends = [pub for pub in publishers if not getattr(pub, 'batched', False)]
        if len(ends) < len(publishers):
            ends.append(batch)
        return tuple(ends)

    def unmatched(self, pub, subs=None):
        """How many of the graph's subscriptions of ``pub``'s topic its writer has not matched.

        Only subscriptions whose QoS is compatible with the publisher's count: an
        incompatible one is never matched. ``subs``: the graph's, if already asked.
        """
        if subs is None:
            subs = self.get_subscriptions_info_by_topic(pub.topic_name)
        offered = pub.qos_profile
        compatible = sum(qos_check_compatible(offered, s.qos_profile)[0]
                         != QoSCompatibility.ERROR for s in subs)
        return max(0, compatible - pub.get_subscription_count())

    def wait_matched(self, pub, timeout):
        """Wait (``timeout`` s at most) until ``pub``'s writer matched the graph's subscribers.

        Before a publisher's first message: a subscriber discovered but not yet
        matched by the writer (discovery matches the two ends apart) would miss it.
        """
        end = time.monotonic() + timeout
        while self.unmatched(pub) and time.monotonic() < end:
            time.sleep(0.002)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """A publisher whose messages are counted in ``published``."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if not getattr(self, '_counting', False):
            return pub
        bus = intraprocess.bus_of(self.context)
        if bus is None:
            return _CountingPublisher(pub, self.published, self)
        return _CountingPublisher(pub, self.published, self,
                                  bus if bus.covers(self, topic) is not None else None,
                                  bus if bus.batches(self, topic) is not None else None)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """A subscription; in a composed process, an intra-process one for the loop's topics.

        (rclpy's time source subscribes to ``/clock`` through this method too.)
        """
        bus = intraprocess.bus_of(self.context)
        local = None if bus is None else bus.covers(self, topic)
        if local is None:
            return super().create_subscription(msg_type, topic, callback, qos_profile,
                                               **kwargs)
        return bus.subscribe(self, local, callback)

    def destroy_subscription(self, subscription):
        """Destroy ``subscription`` (an intra-process one is only unsubscribed)."""
        if isinstance(subscription, intraprocess.Local):
            intraprocess.bus_of(self.context).unsubscribe(subscription)
            return True
        return super().destroy_subscription(subscription)

    def write_counts(self):
        """Write ``published`` to the ``counts_file`` parameter's file (when set)."""
        path = self.get_parameter('counts_file').value
        if path:
            try:
                write_atomic(path, json.dumps(dict(self.published), indent=2, sort_keys=True))
            except OSError as exc:  # a full disk: say so in one line, leave no .tmp
                self.get_logger().error(f'cannot write {path} ({exc.strerror or exc})')

    def close(self):
        """Stop every timer, subscription and service (idempotent); then write the counts."""
        if self._suite_closed:
            return
        self._suite_closed = True
        for timer in list(self.timers):
            timer.cancel()
            self.destroy_timer(timer)
        for sub in list(self.subscriptions):
            self.destroy_subscription(sub)
        bus = intraprocess.bus_of(self.context)
        publishers = list(self.publishers)
        if bus is not None:
            bus.close(self)
            # What the process kept for the recorder goes first, and is waited for too.
            try:
                bus.flush()
            except Exception as exc:  # noqa: BLE001 - a closing node must not raise
                self.get_logger().warning(f'the last batch for the recorder was not sent: {exc}')
            if bus.batch_publisher is not None and bus.batch_publisher not in publishers:
                publishers.append(bus.batch_publisher)
        for srv in list(self.services):
            self.destroy_service(srv)
        end = time.monotonic() + ACK_WAIT
        unacked = []
        for pub in publishers:
            left = max(0.0, end - time.monotonic())
            try:
                if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                    unacked.append(pub.topic_name)
            except Exception:  # noqa: BLE001 - best effort: a closing node must not raise
                break
        if unacked:
            self.get_logger().warning(
                f'closing with messages not acknowledged within {ACK_WAIT} s on: '
                f'{", ".join(sorted(unacked))}')
        self.write_counts()
