"""recorder: write every suite topic into a rosbag2-compatible MCAP bag.

Subscribes generically (``raw=True``: the serialized CDR bytes, never decoded) to
the configured topics, and optionally to every topic that appears on the graph,
and hands the bytes to :class:`auv_reconfig.recording.BagWriter`. The mission
and vehicle files are stored in the bag as attachments ``mission.yaml`` and
``vehicle.yaml`` with their paths in the metadata record ``auv_reconfig``, so a
bag explains itself: with /auv/reconfiguration and /optimizer/progress it says
what was decided, why and with which configuration.

A topic entry is ``name`` (subscribed once a publisher shows its type) or
``name:pkg/msg/Type`` (subscribed at once, so nothing published after start-up
is missed); relative names are resolved in the recorder's namespace, so a
recorder started beside a vehicle's suite (same namespace) records that vehicle.
The subscription QoS follows the publishers' offered QoS as rosbag2 does: best
effort if any publisher is, transient local if all are.

SIGINT and SIGTERM finish the bag (summary, metadata.yaml); after SIGKILL the
file is readable up to the last completed chunk (at most ``chunk_size`` bytes or
``flush_interval`` s of messages are lost). When a write fails (the disk is full)
the bag ends at its last complete chunk (``BagWriter``), the recorder says so in
one error line and stops with exit status 1; a bag it cannot even start (a full
disk at start-up) is one line and status 2. Log times are the wall-clock receive
times (ns since the UNIX epoch), so replay reproduces the recorded timing.

Messages are taken in batches: after one arrives, the recorder waits
``take_period`` s and then takes everything that came meanwhile back to back (the
middleware holds it, up to ``queue_depth`` per topic), instead of waking for each
of the loop's nine messages per control step: a third less CPU at a real-time
factor of 5 (``bench/bench_loop.py``). A message's receive time is then the time
it was taken, at most ``take_period`` after it arrived (0: each as it comes).

``batched`` (what ``auv-reconfig mission --composed`` and the launch file's
``composed:=true`` set) takes the composed loop's per-step topics
(``graph.names.RECORD_BATCHED``: nine messages per control step) from its
``RecordBatch`` messages on ``record_batch`` (``ros.intraprocess``), each batch
the CDR bytes of what the loop published since the last one, and writes every
message to its own topic in the bag as if it had been taken from there (log
time the take time, publish time the loop's); those topics then have no
subscription of their own. The status reports such a topic
matched once the batch subscription matched the loop. Without a composed loop
(the separate executables) nothing comes in batches: leave ``batched`` false.
"""

import time
from datetime import UTC, datetime
from pathlib import Path

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from auv_reconfig.core.files import YAML_LIMIT, FileRefused, read_bytes
from auv_reconfig.core.schema import load_yaml
from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.recording import BagError, BagWriteError, BagWriter
from auv_reconfig.recording.msgdefs import normalize_type
from auv_reconfig.recording.overlap import Overlap
from auv_reconfig.recording.rosqos import message_class, profile_to_dict
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare
from auv_reconfig.ros.qos import LATCHED_QOS
from auv_reconfig.ros.runner import entry, run
from auv_reconfig_interfaces.msg import RecordBatch, RecorderStatus

# The suite's topics and types, from the one list of names (relative: resolved in the
# recorder's namespace, so a recorder beside a vehicle's suite records that vehicle).
SUITE_TOPICS = tuple(names.topic_entries())
# Graph topics no run needs in its log.
_IGNORED = frozenset({'/rosout', '/parameter_events'})
NO_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


def parse_topic_entry(entry):
    """``'name'`` or ``'name:pkg/msg/Type'`` -> (name, type or None); ValueError if bad.

    ``name`` is absolute (``/clock``) or relative to the recorder's namespace (``odom``).
    """
    name, sep, type_name = str(entry).strip().partition(':')
    body = name.lstrip('/').replace('~/', '')
    if not body or any(not part or not (part[0].isalpha() or part[0] == '_')
                       or not all(c.isalnum() or c == '_' for c in part)
                       for part in body.split('/')):
        raise ValueError(f"recorder topic entry must be 'name' or 'name:pkg/msg/Type' (name "
                         f'absolute or relative), got {entry!r}')
    return name, (normalize_type(type_name) if sep else None)


def default_output():
    """``runs/<UTC timestamp>/bag`` under the working directory."""
    return str(Path('runs') / datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ') / 'bag')


def resolve_vehicle(mission_file):
    """The vehicle file a mission names (its ``vehicle`` key, relative to the mission)."""
    try:
        data = load_yaml(mission_file)
    except ValueError:
        return None
    if isinstance(data, dict) and isinstance(data.get('vehicle'), str):
        return str(Path(mission_file).parent / data['vehicle'])
    return None


def adapted_qos(offered, depth):
    """Subscription QoS matching every publisher of a topic (rosbag2's rule)."""
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    if offered and any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered):
        reliability = ReliabilityPolicy.BEST_EFFORT
    if offered and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered):
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def _topic_entries(entries):
    """Why the ``topics`` entries are not acceptable (the first bad one), or None."""
    for item in entries:
        try:
            parse_topic_entry(item)
        except ValueError as exc:
            return str(exc)
    return None


def batch_problem(msg):
    """Why a ``RecordBatch`` cannot be split into its messages (the field), or None."""
    n = len(msg.topics)
    for field in ('types', 'stamps', 'ends'):
        if len(getattr(msg, field)) != n:
            return f'{field} has {len(getattr(msg, field))} entries, topics {n}'
    start = 0
    for i, end in enumerate(msg.ends):
        if end < start:
            return f'ends[{i}] = {end} is before ends[{i - 1}] = {start}'
        start = end
    if start != len(msg.data):
        return f'ends[-1] = {start} but data has {len(msg.data)} bytes'
    return None


# The most callbacks one batch runs (spin): a batch ends before the stop flag waits long.
BATCH_LIMIT = 10_000

PARAMS = [
    Param('output', '', "bag directory to create; '' = runs/<UTC timestamp>/bag",
          read_only=True),
    Param('topics', list(SUITE_TOPICS), "'name' or 'name:pkg/msg/Type' entries; relative "
          'names are resolved in the recorder namespace', check=_topic_entries, read_only=True),
    Param('record_all', False, 'also record every topic discovered (may change live)'),
    Param('batched', False, "take the composed loop's per-step topics from its batches on "
          f"{names.RECORD_BATCH} (auv-reconfig mission --composed sets it)", read_only=True),
    Param('discovery_period', 0.2, 'graph polling period, s', lo=0.01, hi=60.0,
          read_only=True),
    Param('queue_depth', 1000, 'subscription history depth, messages', lo=1, hi=1_000_000,
          read_only=True),
    Param('take_period', 0.01, 'after a message, wait this long and take what came '
          'meanwhile in one go, s (0: each as it comes)', lo=0.0, hi=0.1, read_only=True),
    Param('chunk_size', 256 * 1024, 'uncompressed bytes per MCAP chunk: the most a kill -9 '
          'loses', lo=1024, hi=1 << 30, read_only=True),
    Param('flush_interval', 1.0, 'close a chunk at least this often, s', lo=0.01, hi=3600.0,
          read_only=True),
    Param('fsync', True, 'fsync after each chunk', read_only=True),
    Param('mission_file', '', 'mission YAML to store in the bag', read_only=True),
    Param('vehicle_file', '', "vehicle YAML to store; '' = the mission's", read_only=True),
]


class Recorder(SuiteNode):
    """Records topics into one bag directory until shut down."""

    def __init__(self, **kwargs):
        # Wall time, like rosbag2's recorder: log times are receive times, and its timers
        # must run whether or not anything publishes /clock.
        super().__init__(names.RECORDER, sim_time=False, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)  # before a bag directory is made
        self._depth = int(p['queue_depth'])
        self._take_period = float(p['take_period'])
        self._record_all = bool(p['record_all'])
        self._wanted = {}
        for item in p['topics'] or []:
            name, type_name = parse_topic_entry(item)
            self._wanted[self.resolve_topic_name(name)] = type_name
        # The topics that come in the composed loop's batches (no subscription of their own).
        self._batched = frozenset(self.resolve_topic_name(t) for t in names.RECORD_BATCHED) \
            if p['batched'] else frozenset()
        output = str(p['output']) or default_output()
        mission = str(p['mission_file'])
        vehicle = str(p['vehicle_file']) or (resolve_vehicle(mission) if mission else '')
        files = {}
        for key, path in (('mission', mission), ('vehicle', vehicle)):
            if path:
                try:
                    files[key] = (str(Path(path).resolve()),
                                  read_bytes(path, YAML_LIMIT, 'YAML file'))
                except FileRefused as exc:
                    raise ValueError(f'{key}_file: {exc}') from None
        custom = {f'{k}_file': v[0] for k, v in files.items()}
        self.bag = BagWriter(output, chunk_size=int(p['chunk_size']),
                             flush_interval=float(p['flush_interval']),
                             fsync=bool(p['fsync']), custom_data=custom)
        for key, (_path, data) in files.items():
            self.bag.add_attachment(f'{key}.yaml', data, 'application/yaml')
        if files:
            self.bag.add_metadata('auv_reconfig', {**custom, 'recorder_start':
                                                   datetime.now(UTC).isoformat()})
        self._subs = {}  # name -> (subscription, type, (reliability, durability))
        self._current = {}  # name -> the serial of its live subscription (older ones are stale)
        self.last_message = time.monotonic()
        self.taken = 0  # messages taken from DDS (duplicates included)
        self._overlap = Overlap()  # what a resubscription delivers again (recorded once)
        for name, type_name in self._wanted.items():
            if type_name is not None and name not in self._batched:
                self._subscribe(name, type_name, [])
        self._batch_sub = None
        if self._batched:
            self._batch_sub = self.create_subscription(
                RecordBatch, names.RECORD_BATCH, self._on_batch,
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                           reliability=ReliabilityPolicy.RELIABLE), event_callbacks=NO_EVENTS)
        period = float(p['discovery_period'])
        self._status = None  # the last RecorderStatus contents published
        # Its own status is about the record, not part of it: not recorded, not counted.
        self._counting = False
        self.pub_status = self.create_publisher(RecorderStatus, names.RECORDER_STATUS,
                                                LATCHED_QOS)
        self._counting = True
        self.create_timer(period, self._discover)
        self.exit_code = None
        self.create_timer(min(0.25, float(p['flush_interval']) / 2), self._poll)
        self.get_logger().info(f'recording {len(self._wanted)} topics'
                               f'{" and all discovered" if self._record_all else ""} '
                               f'into {self.bag.path}')

    def _on_change(self, new):
        if 'record_all' in new:
            self._record_all = bool(new['record_all'])
            self.get_logger().info(f"record_all: {self._record_all}")

    def _subscribe(self, name, type_name, offered):
        """(Re)subscribe ``name`` with the QoS its publishers need.

        A replacement subscription is created before the old one goes, and for a
        short while the messages it delivers that were just recorded, in the order
        they were recorded, are dropped: the overlap and a latched (transient local)
        history would otherwise be recorded twice.
        """
        qos = adapted_qos(offered, self._depth)
        key = (qos.reliability, qos.durability)
        current = self._subs.get(name)
        if current is not None and current[2] == key:
            return
        try:
            cls = message_class(type_name)
        except ValueError as exc:
            self.get_logger().warning(f'not recording {name}: {exc}')
            self._subs[name] = (None, type_name, key)
            return
        # No QoS-event handlers (rclpy adds two per subscription by default, which only
        # log; the QoS is matched to the publishers'): a subscription re-created while the
        # events executor spins is then not the case of rclpy issue 1644 (destroying an
        # entity *with* event callbacks).
        serial = self._current[name] = self._current.get(name, 0) + 1
        sub = self.create_subscription(
            cls, name, lambda data, n=name, s=serial: self._on_message(n, data, s),
            qos, raw=True, event_callbacks=NO_EVENTS)
        if current is not None:
            if current[0] is not None:
                self.destroy_subscription(current[0])
            self._overlap.resubscribed(name, time.monotonic())
            self.get_logger().info(f'{name}: resubscribed as {key[0].name.lower()}, '
                                   f'{key[1].name.lower()} to match its publishers')
        self._subs[name] = (sub, type_name, key)

    def _discover(self):
        # Its own status and the loop's batches are about the record, not part of it.
        own = {self.resolve_topic_name(t) for t in (names.RECORDER_STATUS, names.RECORD_BATCH)}
        for name, types in self.get_topic_names_and_types():
            if name in _IGNORED or name in own or not types or name in self._batched:
                continue
            if name not in self._wanted and not self._record_all:
                continue
            type_name = self._wanted.get(name) or normalize_type(types[0])
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(name)]
            if name in self._subs and self._subs[name][0] is None:
                continue
            if name not in self._subs or offered:
                self._subscribe(name, type_name, offered)
        self._publish_status()

    def _publish_status(self):
        """Publish RecorderStatus when what is matched (or ready) changed."""
        rows = []
        batch_matched = self._batch_sub is not None and self._batch_sub.get_publisher_count()
        for name in sorted({*self._subs, *self._batched_recorded()}):
            graph = self.count_publishers(name)
            if name in self._batched:
                matched = graph if batch_matched else 0
            else:
                sub = self._subs[name][0]
                matched = sub.get_publisher_count() if sub is not None else 0
            rows.append((name, graph, matched))
        ready = all(m >= g for _, g, m in rows)
        key = (tuple(rows), ready)
        if key == self._status:
            return
        self._status = key
        counts = self.bag.counts()
        msg = RecorderStatus(bag=str(self.bag.path), ready=ready)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.topics = [r[0] for r in rows]
        msg.graph_publishers = [int(r[1]) for r in rows]
        msg.matched_publishers = [int(r[2]) for r in rows]
        msg.messages = [int(counts.get(r[0], 0)) for r in rows]
        self.pub_status.publish(msg)

    def _batched_recorded(self):
        """The batched topics this recorder records (wanted, or every one with record_all)."""
        if self._record_all:
            return self._batched
        return self._batched & self._wanted.keys()

    def _on_batch(self, msg):
        """Write each message of a composed loop's batch to its own topic."""
        now = time.time_ns()
        self.taken += 1
        self.last_message = time.monotonic()
        if self.bag.failure is not None:
            return
        why = batch_problem(msg)
        if why is not None:
            self.get_logger().error(f'ignored a {names.RECORD_BATCH} message: {why}',
                                    throttle_duration_sec=2.0)
            return
        data = msg.data.tobytes()
        start = 0
        recorded = self._batched_recorded()
        try:
            for name, type_name, stamp, end in zip(msg.topics, msg.types, msg.stamps,
                                                   msg.ends, strict=True):
                if name in recorded:
                    if not self.bag.has_topic(name):
                        self._add_topic(name, self._wanted.get(name) or type_name)
                    self.bag.write(name, data[start:end], now, publish_time=stamp)
                start = end
        except BagWriteError as exc:
            self._stop_on(exc)
        except ValueError as exc:  # a type name that is none
            self.get_logger().error(f'ignored the rest of a {names.RECORD_BATCH} message: '
                                    f'{exc}', throttle_duration_sec=2.0)

    def _add_topic(self, name, type_name):
        """Register ``name`` in the bag with the QoS its publishers offer now."""
        offered = [profile_to_dict(i.qos_profile)
                   for i in self.get_publishers_info_by_topic(name)]
        self.bag.add_topic(name, normalize_type(type_name), offered)

    def _on_message(self, name, data, serial):
        now = time.time_ns()
        self.taken += 1
        self.last_message = time.monotonic()
        # A message the replaced subscription had already taken may still arrive after the
        # swap: it is new, or the copy of one the new subscription delivered (Overlap).
        stale = serial != self._current[name]
        if self._overlap.is_copy(name, data, self.last_message, stale=stale):
            return
        if self.bag.failure is not None:
            return  # the bag ended at its last complete chunk; the node is stopping
        try:
            if not self.bag.has_topic(name):
                self._add_topic(name, self._subs[name][1])
            self.bag.write(name, data, now)
        except BagWriteError as exc:
            self._stop_on(exc)

    def spin(self, executor, timeout_sec):
        """One turn of the spin loop: wait for a message, then take a batch.

        After the first message, ``take_period`` s of sleep let the middleware
        queue what follows; then callbacks run back to back until one takes no
        message (a timer's turn ends the batch early; the rest waits for the next).
        """
        before = self.taken
        executor.spin_once(timeout_sec=timeout_sec)
        if self._take_period <= 0.0 or self.taken == before:
            return
        time.sleep(self._take_period)
        for _ in range(BATCH_LIMIT):
            before = self.taken
            executor.spin_once(timeout_sec=0.0)
            if self.taken == before:
                return

    def _poll(self):
        if self.bag.failure is not None:
            return
        try:
            self.bag.poll()
        except BagWriteError as exc:
            self._stop_on(exc)

    def _stop_on(self, exc):
        """A write failed: the bag ended at its last complete chunk; say so once and stop."""
        self.get_logger().error(f'recording stopped: {exc}')
        self.exit_code = 1

    def drain(self, executor, drain=1.8, quiet_spins=5, spin=0.02):
        """After a stop: take what DDS still holds, so an acknowledged publisher is complete.

        Goes on while a publisher of a recorded topic is still in the graph (it may
        be sending its last messages as it closes) and until ``quiet_spins`` waits of
        ``spin`` s in a row took no message; ``drain`` s at most in all. Quiet is
        counted in empty waits, not in wall time, so a recorder the scheduler leaves
        waiting on a loaded machine still takes the messages queued meanwhile.
        """
        end = time.monotonic() + drain
        idle = 0
        while time.monotonic() < end:
            before = self.taken
            executor.spin_once(timeout_sec=spin)
            idle = idle + 1 if self.taken == before else 0
            if idle >= quiet_spins and not self._publishers_left():
                break

    def _publishers_left(self):
        """True while another node still publishes on a recorded topic."""
        own = self.get_fully_qualified_name()
        batch = [self._batch_sub.topic_name] if self._batch_sub is not None else []
        for name in [*self._subs, *batch]:
            for info in self.get_publishers_info_by_topic(name):
                if f'{info.node_namespace.rstrip("/")}/{info.node_name}' != own:
                    return True
        return False

    def close(self):
        """Finish the bag (summary, metadata.yaml), then the base class's close; idempotent."""
        if self.bag.failure is None:
            try:
                self.bag.close()
            except BagWriteError as exc:
                self._stop_on(exc)
            else:
                counts = self.bag.counts()
                self.get_logger().info(f'bag {self.bag.path} closed: {sum(counts.values())} '
                                       f'messages on {len(counts)} topics')
        super().close()


def main(args=None):
    """Entry point of ``ros2 run auv_reconfig recorder``."""
    return run(Recorder, args, name=names.RECORDER,
               startup_errors=(ValueError, BagError))


console = entry(main)

if __name__ == '__main__':
    console()
