"""A recorded run as data: a rosbag2 MCAP bag's suite topics, decoded, on one sim-time axis.

Reads any rosbag2 MCAP bag carrying the suite's topics, decoded from the bag's
own message definitions with ``mcap_ros2`` (no ROS installation needed). The
suite's names are relative (``auv_reconfig.graph.names``), so a bag holds them
under the vehicle's namespace (``/auv/odom``); the namespace is found from the
bag, or given when a bag holds several vehicles. Time is sim time: header
stamps where messages have them, else the log time mapped through /clock.
No rclpy here: the report and the bring-up's summary use it on any machine.

A recording the bring-up restarted is several bags (``bag``, ``bag-2``, …): given
them, or the run folder that holds them, the run is read from every segment in
order. A restarted recorder receives the latched (transient local) history of
its topics again; those copies, the first messages of a segment that repeat the
last ones recorded before it byte for byte and in order, are dropped, so each
event appears once.
"""

import tempfile
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from auv_reconfig.graph import names
from auv_reconfig.recording import BagError, BagReader, bag_segments
from auv_reconfig.recording.overlap import Overlap
from auv_reconfig.recording.qos import load_profiles

if TYPE_CHECKING:  # for an annotation: loaded where it is used, by _load_vehicle
    from auv_reconfig.core.vehicle import Vehicle

# Report keys of the suite topics (relative names, or absolute ones by convention).
TOPICS = {
    'clock': names.CLOCK,
    'odom': names.ODOM,
    'state': names.THRUSTER_STATE,
    'command': names.THRUSTER_COMMAND,
    'setpoint': names.THRUSTER_SETPOINT,
    'saturated': names.ALLOCATION_SATURATED,
    'integral': names.CONTROL_INTEGRAL,
    'reference': names.REFERENCE,
    'status': names.MISSION_STATUS,
    'reconfiguration': names.RECONFIGURATION,
    'faults': names.FAULTS,
    'progress': names.OPTIMIZER_PROGRESS,
    'diagnostics': names.DIAGNOSTICS,
}


class ReportError(ValueError):
    """Input a run cannot be read from (bad vehicle file, several vehicles, unwritable output)."""


def bag_namespace(topics: Collection[str], namespace: str | None = None) -> str:
    """The namespace of the suite's topics in a bag (``''`` for the root one).

    ``topics`` are the bag's topic names. With ``namespace`` given it is checked;
    otherwise it is the one namespace under which the bag holds suite topics
    (ReportError naming the candidates when there are several).
    """
    relative = [t for t in TOPICS.values() if not t.startswith('/')]
    if namespace is not None:
        ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
        if not any(names.resolve(t, ns) in topics for t in relative):
            raise ReportError(f'no suite topics under namespace {ns or "/"!r} in the bag')
        return ns
    found = sorted({t[:-len(rel) - 1] for t in topics for rel in relative
                    if t.endswith('/' + rel)})
    if len(found) > 1:
        raise ReportError('the bag holds suite topics under several namespaces '
                          f'({", ".join(n or "/" for n in found)}): choose one with --namespace')
    return found[0] if found else ''


def _stamp_ns(msg):
    header = getattr(msg, 'header', None)
    if header is None:
        return 0
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class TimeBase:
    """Log time (ns) -> sim time (ns), from /clock or stamped messages; identity if none."""

    def __init__(self, log_ns: ArrayLike, sim_ns: ArrayLike):
        order = np.argsort(log_ns, kind='stable')
        self.log = np.asarray(log_ns, dtype=np.int64)[order]
        self.sim = np.maximum.accumulate(np.asarray(sim_ns, dtype=np.float64)[order]) \
            if len(order) else np.zeros(0)

    def __call__(self, log_ns: ArrayLike) -> np.ndarray:
        """Sim time in ns of log time(s) ``log_ns`` (float)."""
        if len(self.log) < 2:
            return np.asarray(log_ns, dtype=np.float64)
        return np.interp(np.asarray(log_ns, dtype=np.float64), self.log.astype(np.float64),
                         self.sim)


@dataclass
class Series:
    """Messages of one topic: sim times (s since the run start) and decoded messages."""

    t: np.ndarray
    msgs: list[Any]

    def __len__(self) -> int:
        return len(self.msgs)


@dataclass
class RunData:
    """A bag's suite topics, decoded, on one sim-time axis (s from the first message)."""

    bag: str
    series: dict[str, Series]
    notes: list[str]
    mission: dict[Any, Any] | None
    vehicle: "Vehicle | None"
    t0_ns: float = 0.0
    namespace: str = ''

    def topic(self, key: str) -> str:
        """Full name in this bag of the topic of ``key`` (see TOPICS)."""
        return names.resolve(TOPICS[key], self.namespace)

    def has(self, key: str) -> bool:
        """True when the bag had messages on the topic of ``key`` (see TOPICS)."""
        return key in self.series and len(self.series[key]) > 0


def _latched(info):
    """True when a topic's publishers offered transient local durability (a latched topic)."""
    try:
        return any(p.get('durability') == 'transient_local'
                   for p in load_profiles(info.offered_qos_profiles))
    except (ValueError, TypeError, AttributeError):
        return False


def load_run(path: str | Path | Sequence[str | Path], vehicle_file: str | Path | None = None,
             mission_file: str | Path | None = None, namespace: str | None = None) -> RunData:
    """Read a run into :class:`RunData`; BagError / ReportError for unusable input.

    ``path`` is a bag, a run folder (every segment of its recording) or a list of
    either; the segments are read in order as one run (module docstring).
    """
    notes = []
    paths = [p for item in ([path] if isinstance(path, (str, Path)) else path)
             for p in bag_segments(item)]
    bags = [BagReader(p) for p in paths]
    for b in bags:
        if b.recovered:
            where = f' ({b.mcap_path.parent.name})' if len(bags) > 1 else ''
            notes.append(f'bag{where} was not closed (recorder killed?): read up to its last '
                         'complete chunk')
    bag = bags[0]
    topics = {name: info for b in reversed(bags) for name, info in b.topics.items()}
    ns = bag_namespace(topics, namespace)
    full = {key: names.resolve(rel, ns) for key, rel in TOPICS.items()}
    keys = {topic: key for key, topic in full.items()
            if any(topic in b.topics and b.topics[topic].count > 0 for b in bags)}
    raw: dict[str, list[tuple[int, Any]]] = {key: [] for key in keys.values()}
    overlap = Overlap(window=float('inf'))
    dropped = 0
    for i, b in enumerate(bags):
        wanted = [t for t in keys if t in b.topics]
        latched = {t for t in wanted if _latched(b.topics[t])}
        if i:
            for t in latched:
                overlap.resubscribed(t, 0.0)
        for m, msg in b.decoded(wanted):  # one pass over the chunks for every topic
            if m.topic in latched and overlap.is_copy(m.topic, m.data, 0.0):
                dropped += 1
                continue
            raw[keys[m.topic]].append((m.log_time, msg))
    if len(bags) > 1:
        notes.append(f'read {len(bags)} segments of a restarted recording '
                     f'({", ".join(b.mcap_path.parent.name for b in bags)}); {dropped} latched '
                     'messages a restarted recorder received again were dropped')
    if not raw:
        raise BagError(f'{bag.mcap_path}: none of the suite topics '
                       f'({", ".join(full.values())}) is in this bag')
    # Sim time from /clock when recorded, else from stamped odometry or status.
    pairs = []
    if 'clock' in raw:
        pairs = [(lt, m.clock.sec * 1_000_000_000 + m.clock.nanosec) for lt, m in raw['clock']]
    else:
        for key in ('odom', 'state', 'status'):
            pairs = [(lt, _stamp_ns(m)) for lt, m in raw.get(key, []) if _stamp_ns(m) > 0]
            if pairs:
                break
    timebase = TimeBase([p[0] for p in pairs], [p[1] for p in pairs])
    sim = {}
    for key, items in raw.items():
        t = []
        for lt, m in items:
            s = _stamp_ns(m)
            t.append(float(s) if s > 0 else float(timebase(lt)))
        sim[key] = np.asarray(t)
    t0 = min(float(v.min()) for v in sim.values() if len(v))
    series = {k: Series((sim[k] - t0) * 1e-9, [m for _, m in raw[k]]) for k in raw}
    mission = _load_mission_yaml(bag, mission_file, notes)
    vehicle = _load_vehicle(bag, vehicle_file, notes)
    return RunData(', '.join(str(b.mcap_path) for b in bags), series, notes, mission, vehicle,
                   t0, ns)


def _load_mission_yaml(bag, mission_file, notes):
    """The mission mapping, read and its turbine block checked by the mission loader's rules."""
    from auv_reconfig.core.schema import ConfigError, load_yaml, parse_yaml

    if mission_file is not None:
        try:
            return _with_turbine(load_yaml(mission_file), mission_file)
        except ConfigError as exc:
            raise ReportError(str(exc)) from None
    data = bag.attachments.get('mission.yaml')
    if data is None:
        notes.append('no mission file in the bag: the turbine is not drawn')
        return None
    source = 'mission.yaml in the bag'
    try:
        return _with_turbine(parse_yaml(data.decode('utf-8'), source), source)
    except (UnicodeDecodeError, ConfigError) as exc:
        notes.append(f'the mission file stored in the bag is unusable ({exc}): the turbine '
                     'is not drawn')
        return None


def _with_turbine(data, source):
    from auv_reconfig.core.mission import load_turbine
    from auv_reconfig.core.schema import Fields

    f = Fields(data, source)
    return {**data, 'turbine': load_turbine(f.sub('turbine'))} if f.has('turbine') else data


def _load_vehicle(bag, vehicle_file, notes):
    from auv_reconfig.core.vehicle import load_vehicle

    if vehicle_file is not None:
        try:
            return load_vehicle(vehicle_file)
        except (OSError, ValueError) as exc:
            raise ReportError(str(exc)) from None
    data = bag.attachments.get('vehicle.yaml')
    if data is None:
        notes.append('no vehicle file in the bag (give --vehicle): energy not computed')
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'vehicle.yaml'
        path.write_bytes(data)
        try:
            return load_vehicle(path)
        except (OSError, ValueError) as exc:
            notes.append(f'the vehicle file stored in the bag is unusable ({exc}): '
                         'energy not computed')
            return None


def joint_table(series: Series, suffix: str, attr: str) -> tuple[list[str], np.ndarray]:
    """(thruster names, (K, N) array) of ``attr`` for joints ``<thruster>_<suffix>``.

    A joint missing from a message gives NaN at that sample.
    """
    names = []
    for m in series.msgs:
        for j in m.name:
            if j.endswith('_' + suffix) and j[:-len(suffix) - 1] not in names:
                names.append(j[:-len(suffix) - 1])
    out = np.full((len(series.msgs), len(names)), np.nan)
    for k, m in enumerate(series.msgs):
        values = getattr(m, attr)
        for idx, j in enumerate(m.name):
            if j.endswith('_' + suffix) and idx < len(values):
                out[k, names.index(j[:-len(suffix) - 1])] = values[idx]
    return names, out
