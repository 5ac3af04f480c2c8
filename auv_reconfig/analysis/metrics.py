"""Per-task figures of a recorded run: tracking RMS, energy, time saturated, latencies.

Per task (the spans of ``mission_status`` in state ``running``):

* tracking RMS, m: from ``mission_status.tracking_error`` over the task, and
  independently from ``odom`` against ``reference`` (the tracking point
  p + R(q) r_tp of the configuration in use, r_tp from ``reconfiguration``);
* energy, J: ∫ Σ_i P(T_i) dt with the thrusts of ``thruster_state``
  (``<thruster>_propeller`` effort, N) and the power model of ``core.thrusters``;
* time saturated, %: share of the task during which ``allocation_saturated``
  was true (sample and hold);
* reconfiguration latency, s: ``latency`` of the task's ``reconfiguration`` event.

A topic the bag lacks leaves its figure out with a note; it is not an error.
"""

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from auv_reconfig.analysis.rundata import RunData, joint_table


@dataclass
class Segment:
    """One task as flown: index, name and sim-time span (s)."""

    index: int
    name: str
    start: float
    end: float


def task_segments(run: RunData) -> list[Segment]:
    """Running spans of each task from /auv/mission_status (the whole run if absent)."""
    if not run.has('status'):
        ends = [float(s.t[-1]) for s in run.series.values() if len(s)]
        run.notes.append(f'no {run.topic("status")}: the whole bag is reported as one task')
        return [Segment(0, 'whole run', 0.0, max(ends) if ends else 0.0)]
    s = run.series['status']
    segs = []
    current = None
    for t, m in zip(s.t, s.msgs, strict=True):
        key = (int(m.task_index), str(m.task_name))
        if m.state == 'running':
            if current is not None and (current.index, current.name) == key:
                current.end = float(t)
            else:
                current = Segment(key[0], key[1], float(t), float(t))
                segs.append(current)
        else:
            current = None
    if not segs:
        states = ', '.join(sorted({str(m.state) for m in s.msgs}))
        run.notes.append(f'{run.topic("status")} never reports state "running" (only: {states}):'
                         ' the whole bag is reported as one task')
        ends = [float(x.t[-1]) for x in run.series.values() if len(x)]
        return [Segment(0, 'whole run', 0.0, max(ends))]
    return segs


def _in(t, seg):
    return (t >= seg.start) & (t <= seg.end)


def time_weighted_rms(t: ArrayLike, e: ArrayLike) -> float:
    """RMS of a sampled signal, trapezoidal in time; the plain RMS for one sample."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    if len(e) == 0:
        return math.nan
    if len(e) == 1 or t[-1] <= t[0]:
        return float(np.sqrt(np.mean(e**2)))
    return float(np.sqrt(np.trapezoid(e**2, t) / (t[-1] - t[0])))


def hold_fraction(t: ArrayLike, flag: ArrayLike, start: float, end: float) -> float:
    """Share of [start, end] during which a sample-and-hold boolean signal is true."""
    if end <= start:
        return math.nan
    t = np.asarray(t, float)
    flag = np.asarray(flag, bool)
    before = np.nonzero(t <= start)[0]
    edges = [start]
    values = [bool(flag[before[-1]]) if len(before) else False]
    inside = (t > start) & (t < end)
    edges += list(t[inside])
    values += list(flag[inside])
    edges.append(end)
    widths = np.diff(edges)
    return float(np.sum(widths[np.asarray(values, bool)]) / (end - start))


def power_series(run: RunData
                 ) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray | None] | None:
    """(t, names, thrust (K, N) N, power (K,) W) from /auv/thruster_state, or None."""
    if not run.has('state'):
        return None
    s = run.series['state']
    names, thrust = joint_table(s, 'propeller', 'effort')
    if not names:
        return None
    if run.vehicle is None:
        return s.t, names, thrust, None
    power = run.vehicle.thrusters.power(np.nan_to_num(thrust), run.vehicle.rho).sum(axis=1)
    return s.t, names, thrust, power


def tracking_points(run: RunData) -> list[tuple[float, np.ndarray]]:
    """[(sim time s, r_tp (3,) m)] of the configurations applied, from /auv/reconfiguration."""
    out = [(0.0, np.zeros(3))]
    if run.has('reconfiguration'):
        s = run.series['reconfiguration']
        for t, m in zip(s.t, s.msgs, strict=True):
            if m.success and m.applied:
                p = m.new_config.tracking_point
                out.append((float(t), np.array([p.x, p.y, p.z])))
    return out


def _quat_rot(q):
    w, x, y, z = q.w, q.x, q.y, q.z
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def odom_vs_reference(run: RunData
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """(t, tracking-point position (K,3), reference (K,3), error (K,)) or None.

    The reference is held from its last message before each odometry sample.
    """
    if not (run.has('odom') and run.has('reference')):
        return None
    o, r = run.series['odom'], run.series['reference']
    times, points = [], []
    for t, m in zip(r.t, r.msgs, strict=True):
        if m.points and m.points[0].transforms:
            tr = m.points[0].transforms[0].translation
            times.append(t)
            points.append((tr.x, tr.y, tr.z))
    if not times:
        return None
    ref_t, ref_p = np.asarray(times), np.asarray(points)
    tps = tracking_points(run)
    tp_times = np.array([t for t, _ in tps])
    pos_rows, ref_rows, keep = [], [], []
    for k, (t, m) in enumerate(zip(o.t, o.msgs, strict=True)):
        i = np.searchsorted(ref_t, t, side='right') - 1
        if i < 0:
            continue
        p = m.pose.pose.position
        r_tp = tps[int(np.searchsorted(tp_times, t, side='right') - 1)][1]
        pos_rows.append(np.array([p.x, p.y, p.z]) + _quat_rot(m.pose.pose.orientation) @ r_tp)
        ref_rows.append(ref_p[i])
        keep.append(k)
    if not keep:
        return None
    pos, ref = np.asarray(pos_rows), np.asarray(ref_rows)
    return o.t[keep], pos, ref, np.linalg.norm(pos - ref, axis=1)


@dataclass
class TaskFigures:
    """Metrics of one task; NaN where the bag lacks the topic."""

    index: int
    task: str
    start: float  # s
    duration: float  # s
    tracking_rms_status: float = math.nan  # m
    tracking_rms_odom: float = math.nan  # m
    energy: float = math.nan  # J
    saturated_percent: float = math.nan  # %
    reconfiguration_latency: float = math.nan  # s
    configuration: str = ''


@dataclass
class Report:
    """Everything the report prints and writes."""

    bag: str
    tasks: list[TaskFigures]
    reconfigurations: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)
    # injected / detected / cleared, in order
    faults: list[dict[str, Any]] = field(default_factory=list)
    animation: str | None = None  # path of the mission's animation, when written
    animation_s: float = 0.0  # wall s it took


def compute(run: RunData) -> Report:
    """The per-task metrics of a run (:class:`Report` without plots)."""
    segs = task_segments(run)
    tracking = odom_vs_reference(run)
    powers = power_series(run)
    if tracking is None:
        run.notes.append(f'no {run.topic("odom")} with {run.topic("reference")}: no '
                         'odometry-based tracking RMS')
    if powers is None:
        run.notes.append(f'no propeller thrusts on {run.topic("state")}: energy not computed')
    if not run.has('saturated'):
        run.notes.append(f'no {run.topic("saturated")}: time saturated not computed')
    if not run.has('reconfiguration'):
        run.notes.append(f'no {run.topic("reconfiguration")}: no reconfiguration latency')
    events: list[dict[str, Any]] = []
    if run.has('reconfiguration'):
        s = run.series['reconfiguration']
        for t, m in zip(s.t, s.msgs, strict=True):
            events.append({'time': float(t), 'task': str(m.task_name),
                           'task_index': int(m.task_index), 'trigger': str(m.trigger),
                           'source': str(getattr(m, 'source', '')),
                           'baseline_objective': float(getattr(m, 'baseline_objective',
                                                               math.nan)),
                           'refined_objective': float(getattr(m, 'refined_objective',
                                                              math.nan)),
                           'steps_to_apply': int(getattr(m, 'steps_to_apply', -1)),
                           'success': bool(m.success),
                           'applied': bool(m.applied), 'latency': float(m.latency),
                           'old': str(m.old_config.name), 'new': str(m.new_config.name),
                           'predicted_gain': float(m.predicted_gain),
                           'generations': int(m.generations), 'cached': bool(m.cached),
                           'message': str(m.message),
                           'new_azimuth_deg': [math.degrees(a) for a in m.new_config.azimuth],
                           'new_elevation_deg': [math.degrees(a)
                                                 for a in m.new_config.elevation],
                           'new_kp': list(m.new_config.kp), 'new_kd': list(m.new_config.kd),
                           'new_tracking_point': [m.new_config.tracking_point.x,
                                                  m.new_config.tracking_point.y,
                                                  m.new_config.tracking_point.z]})
    faults: list[dict[str, Any]] = []
    if run.has('faults'):
        s = run.series['faults']
        for t, m in zip(s.t, s.msgs, strict=True):
            faults.append({'time': float(t), 'thruster': str(m.thruster), 'kind': str(m.kind),
                           'source': str(m.source), 'message': str(m.message)})
    tasks = []
    for seg in segs:
        tm = TaskFigures(seg.index, seg.name, seg.start, seg.end - seg.start)
        if run.has('status'):
            s = run.series['status']
            mask = _in(s.t, seg)
            msgs = [m for m, k in zip(s.msgs, mask, strict=True) if k]
            tm.tracking_rms_status = time_weighted_rms(
                s.t[mask], [m.tracking_error for m in msgs])
            tm.configuration = msgs[-1].configuration if msgs else ''
        if tracking is not None:
            t, _, _, err = tracking
            mask = _in(t, seg)
            tm.tracking_rms_odom = time_weighted_rms(t[mask], err[mask])
        if powers is not None and powers[3] is not None:
            t, p = powers[0], powers[3]
            mask = _in(t, seg)
            tm.energy = float(np.trapezoid(p[mask], t[mask])) if mask.sum() > 1 else 0.0
        if run.has('saturated'):
            s = run.series['saturated']
            frac = hold_fraction(s.t, [m.data for m in s.msgs], seg.start, seg.end)
            tm.saturated_percent = 100.0 * frac
        matching = [e for e in events if e['task'] == seg.name]
        if matching:
            tm.reconfiguration_latency = matching[-1]['latency']
        tasks.append(tm)
    return Report(run.bag, tasks, events, run.notes, faults=faults)


def task_segments_quiet(run: RunData) -> list[Segment]:
    """task_segments without adding its notes a second time."""
    notes = list(run.notes)
    segs = task_segments(run)
    run.notes[:] = notes
    return segs
