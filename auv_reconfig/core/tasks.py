"""Mission tasks and their reference trajectories (seed paper, Section 5).

Every task yields, for the tracking point, a pose reference η_d = (x, y, z, φ,
θ, ψ) in NED with its first and second time derivatives, sampled at the
control step. Roll and pitch references are zero: the restoring moment (CG below
CB) keeps them, and allocation weights them low.

Speed profile (all kinds): along a path of length S the speed rises from 0 to
the cruise speed V with a smoothstep of duration T_a, cruises, and falls back
symmetrically, so velocity and acceleration are continuous; T_a is chosen so
the peak acceleration 1.5 V / T_a stays below ``MAX_ACCEL``.

Kinds
-----
transit
    Straight line from ``start`` to ``goal`` (depth may change), heading along
    the horizontal track.
survey
    Helix of ``radius`` and ``turns`` around ``center``, descending
    ``depth_change``, starting at polar angle ``start_angle``, with the heading
    toward the centre (ψ = a + π): circling a structure while looking at it.
station_keeping
    Approach from ``start`` to ``goal`` with the same profile, then hold
    ``goal`` at heading ``yaw`` until ``duration``.
"""

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .math3d import wrap_angle
from .schema import ConfigError, Fields

KINDS = ("transit", "survey", "station_keeping")
MAX_ACCEL = 0.1  # m/s^2, gentle for a 1-2 m AUV
MIN_RAMP = 3.0  # s
SETTLE_TIME = 5.0  # s of hold appended to a transit when no duration is given


@dataclass(frozen=True)
class Task:
    """One mission task (field meanings: module docstring). Units m, s, rad, m/s."""

    name: str
    kind: str
    dt: float = 0.05
    duration: float = 0.0
    start: tuple[float, ...] = (0.0, 0.0, 0.0)
    goal: tuple[float, ...] = (0.0, 0.0, 0.0)
    center: tuple[float, ...] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    turns: float = 0.0
    depth_change: float = 0.0
    start_angle: float = 0.0
    speed: float = 0.0
    yaw: float = 0.0
    current: tuple[float, ...] = (0.0, 0.0, 0.0)
    start_time: float = 0.0  # s into the task where this (rest of the) task begins
    source: str = field(default="", compare=False)

    # -- geometry ----------------------------------------------------------
    def _path_length(self):
        if self.kind == "survey":
            return float(np.hypot(2 * np.pi * self.turns * self.radius, self.depth_change))
        return float(np.linalg.norm(np.subtract(self.goal, self.start)))

    def _ramp(self):
        return max(MIN_RAMP, 1.5 * self.speed / MAX_ACCEL) if self.speed > 0 else MIN_RAMP

    def motion_time(self) -> float:
        """Time spent moving along the path, s."""
        length = self._path_length()
        if length < 1e-9:
            return 0.0
        ramp = self._ramp()
        return max(length / self.speed + ramp, 2.0 * ramp) if self.speed > 0 else 0.0

    def total_duration(self) -> float:
        """Task length in s: ``duration`` when given, else motion time plus settling."""
        if self.duration > 0:
            return self.duration
        return self.motion_time() + (SETTLE_TIME if self.kind != "survey" else 0.0)

    @property
    def steps(self) -> int:
        """Number of control steps of the task (from ``start_time`` on)."""
        return int(round((self.total_duration() - self.start_time) / self.dt))

    def start_pose(self) -> np.ndarray:
        """Reference pose (x, y, z, φ, θ, ψ) where the task (or its rest) begins."""
        return self.reference(np.array([self.start_time]))[0][0]

    def rest(self, t: float) -> "Task":
        """The same task from ``t`` s into it on: what is left to fly (same reference)."""
        if not 0.0 <= t < self.total_duration():
            raise ValueError(f"start_time: must be in [0, {self.total_duration():.2f}) s for "
                             f"task {self.name!r}, got {t}")
        return replace(self, start_time=float(t))

    def end_pose(self) -> np.ndarray:
        """Reference pose at the end of the task."""
        return self.reference(np.array([self.total_duration()]))[0][0]

    def heading(self) -> float:
        """Constant heading of a transit or station keeping, rad."""
        d = np.subtract(self.goal, self.start)
        if self.kind == "transit" and np.hypot(d[0], d[1]) > 1e-6:
            return float(np.arctan2(d[1], d[0]))
        return self.yaw

    # -- reference ---------------------------------------------------------
    def times(self) -> np.ndarray:
        """Control instants t_k = t_0 + k dt, k = 0..steps-1, s (t_0 = ``start_time``)."""
        return self.start_time + np.arange(self.steps) * self.dt

    def reference(self, t: ArrayLike | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose reference and derivatives at times ``t`` (default: every control step).

        Returns
        -------
        eta_d, eta_d_dot, eta_d_ddot : ndarray (K, 6)
            NED position (m) and Euler angles (rad; ψ continuous, not wrapped),
            their rates and accelerations.
        """
        t = self.times() if t is None else np.asarray(t, dtype=float)
        lam, lam_d, lam_dd = _profile(t, self._path_length(), self.speed, self._ramp())
        pos = np.zeros((len(t), 6))
        vel = np.zeros_like(pos)
        acc = np.zeros_like(pos)
        if self.kind == "survey":
            sweep = 2.0 * np.pi * self.turns
            a = self.start_angle + sweep * lam
            ca, sa = np.cos(a), np.sin(a)
            c = np.asarray(self.center, dtype=float)
            r = self.radius
            a_d, a_dd = sweep * lam_d, sweep * lam_dd
            pos[:, 0], pos[:, 1] = c[0] + r * ca, c[1] + r * sa
            pos[:, 2] = c[2] + self.depth_change * lam
            vel[:, 0], vel[:, 1] = -r * sa * a_d, r * ca * a_d
            vel[:, 2] = self.depth_change * lam_d
            acc[:, 0] = -r * (ca * a_d**2 + sa * a_dd)
            acc[:, 1] = -r * (sa * a_d**2 - ca * a_dd)
            acc[:, 2] = self.depth_change * lam_dd
            pos[:, 5], vel[:, 5], acc[:, 5] = a + np.pi, a_d, a_dd
        else:
            p0 = np.asarray(self.start, dtype=float)
            d = np.asarray(self.goal, dtype=float) - p0
            pos[:, :3] = p0 + np.outer(lam, d)
            vel[:, :3] = np.outer(lam_d, d)
            acc[:, :3] = np.outer(lam_dd, d)
            pos[:, 5] = self.heading()
        return pos, vel, acc

    def with_start(self, start: Iterable[float]) -> "Task":
        """The same task starting from ``start`` (used to chain mission tasks)."""
        return replace(self, start=tuple(float(v) for v in start))


# A quintic x(τ) = 10τ³ − 15τ⁴ + 6τ⁵ peaks at |ẍ| = 10/√3 · d / T².
_QUINTIC_PEAK = 10.0 / np.sqrt(3.0)
MIN_TRANSFER = 1.0  # s, the shortest transfer


@dataclass(frozen=True)
class Transfer:
    """A smooth move of the tracking point's pose from ``p0`` to ``p1`` (6,) between tasks.

    When a configuration with another tracking point is applied at a task change,
    the new point is off the task's start pose; holding the start there would ask
    the controller for a step. The transfer instead starts where the new point is
    and reaches the start with zero velocity and acceleration at both ends (a
    quintic in each coordinate, heading wrapped), as fast as ``accel`` m/s² (and
    rad/s² in heading) allows, and holds it afterwards.
    """

    t0: float
    duration: float
    p0: tuple[float, ...]
    p1: tuple[float, ...]

    @classmethod
    def between(cls, t0: float, p0: ArrayLike, p1: ArrayLike, accel: float = MAX_ACCEL
                ) -> "Transfer":
        """The transfer from pose ``p0`` to ``p1`` starting at ``t0`` s."""
        p0 = np.asarray(p0, dtype=float)
        p1 = np.asarray(p1, dtype=float)
        d = p1 - p0
        d[3:] = wrap_angle(d[3:])
        reach = max(float(np.linalg.norm(d[:3])), float(np.max(np.abs(d[3:]))))
        duration = max(MIN_TRANSFER, float(np.sqrt(_QUINTIC_PEAK * reach / accel)))
        return cls(float(t0), duration, tuple(p0), tuple(p0 + d))

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pose, velocity, acceleration) (6,) each at ``t`` s (``p1`` at rest after the end)."""
        p0, p1 = np.asarray(self.p0), np.asarray(self.p1)
        tau = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        x = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
        xd = 30 * tau ** 2 * (1 - tau) ** 2 / self.duration
        xdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration ** 2
        if tau >= 1.0:
            xd = xdd = 0.0
        pose = p0 + (p1 - p0) * x
        pose[3:] = wrap_angle(pose[3:])
        return pose, (p1 - p0) * xd, (p1 - p0) * xdd

    @property
    def end(self) -> float:
        """When the tracking point is at ``p1``, s."""
        return self.t0 + self.duration


def _profile(t, length, speed, ramp):
    """Normalised path parameter λ(t) ∈ [0, 1] with λ̇, λ̈ (smoothstep speed ramps)."""
    lam = np.ones_like(t)
    lam_d = np.zeros_like(t)
    lam_dd = np.zeros_like(t)
    if length < 1e-9 or speed <= 0:
        return lam, lam_d, lam_dd
    cruise = max(length / speed - ramp, 0.0)
    v = length / (cruise + ramp)  # actual cruise speed (≤ speed when the path is short)
    total = cruise + 2.0 * ramp
    s = np.empty_like(t)
    sd = np.empty_like(t)
    sdd = np.empty_like(t)
    tc = np.clip(t, 0.0, total)
    # Ramp up: speed v·σ(x), σ = 3x² − 2x³, x = t / ramp.
    x = np.clip(tc / ramp, 0.0, 1.0)
    up = tc <= ramp
    s[up] = v * ramp * (x[up] ** 3 - 0.5 * x[up] ** 4)
    sd[up] = v * (3 * x[up] ** 2 - 2 * x[up] ** 3)
    sdd[up] = v / ramp * (6 * x[up] - 6 * x[up] ** 2)
    mid = (tc > ramp) & (tc <= ramp + cruise)
    s[mid] = v * ramp / 2.0 + v * (tc[mid] - ramp)
    sd[mid] = v
    sdd[mid] = 0.0
    down = tc > ramp + cruise
    y = np.clip((total - tc[down]) / ramp, 0.0, 1.0)
    s[down] = length - v * ramp * (y**3 - 0.5 * y**4)
    sd[down] = v * (3 * y**2 - 2 * y**3)
    sdd[down] = -v / ramp * (6 * y - 6 * y**2)
    moving = (t >= 0.0) & (t <= total)
    lam = s / length
    lam_d = np.where(moving, sd / length, 0.0)
    lam_dd = np.where(moving, sdd / length, 0.0)
    return lam, lam_d, lam_dd


_TASK_FIELDS = {
    "name", "kind", "dt", "duration", "start", "goal", "center", "radius", "turns",
    "depth_change", "start_angle_deg", "speed", "yaw_deg", "current", "description",
    "start_time",
}
MAX_TASK_STEPS = 1_000_000  # control steps of one task: 5.6 h at 50 Hz
MIN_TRANSIT = 1e-3  # m: a transit shorter than this goes nowhere
POSITION_LIMIT = 1e6  # m: |x|, |y|, |z| of a task's points (float64 keeps 1e-10 m there)


def load_task(f: Fields, default_dt: float = 0.05, start: Iterable[float] | None = None
              ) -> Task:
    """Read one task mapping. ``start`` (the previous task's end) fills a missing ``start``."""
    f.reject_unknown(_TASK_FIELDS)
    kind = f.str("kind", choices=KINDS)
    common: dict[str, Any] = dict(
        name=f.str("name"), kind=kind,
        dt=f.float("dt", default_dt, lo=1e-3, hi=1.0),
        duration=f.float("duration", 0.0, lo=0.0, hi=3600.0),
        current=f.vector("current", 3, (0.0, 0.0, 0.0), lo=-3.0, hi=3.0),
        source=f.source,
    )
    if kind == "survey":
        task = Task(**common, center=f.vector("center", 3, lo=-POSITION_LIMIT,
                                              hi=POSITION_LIMIT),
                    radius=f.float("radius", lo=0.0, lo_open=True, hi=POSITION_LIMIT),
                    turns=f.float("turns", lo=0.0, lo_open=True, hi=20.0),
                    depth_change=f.float("depth_change", 0.0, lo=-POSITION_LIMIT,
                                         hi=POSITION_LIMIT),
                    start_angle=np.radians(f.float("start_angle_deg", 0.0, lo=-360.0,
                                                   hi=360.0)),
                    speed=f.float("speed", lo=0.0, lo_open=True, hi=5.0))
    else:
        if f.has("start") or start is None:
            p0 = f.vector("start", 3, lo=-POSITION_LIMIT, hi=POSITION_LIMIT)
        else:
            p0 = tuple(float(v) for v in start)
        # A transit needs its speed; station keeping approaches at 0.3 m/s by default.
        task = Task(**common, start=p0,
                    goal=f.vector("goal", 3, lo=-POSITION_LIMIT, hi=POSITION_LIMIT),
                    speed=(f.float("speed", lo=0.0, lo_open=True, hi=5.0) if kind == "transit"
                           else f.float("speed", 0.3, lo=0.0, lo_open=True, hi=5.0)),
                    yaw=np.radians(f.float("yaw_deg", 0.0, lo=-360.0, hi=360.0)))
    if kind == "station_keeping" and task.duration <= 0:
        raise f.error("duration", "is required (> 0) for station keeping")
    if kind == "transit" and task._path_length() < MIN_TRANSIT:
        # Else the task would hold where it starts and the next one be blamed for the gap.
        raise f.error("goal", f"is {task._path_length():.3g} m from the start "
                      f"{list(task.start)}: a transit must move (at least {MIN_TRANSIT * 1e3:g} "
                      "mm); use kind station_keeping to hold a point", list(task.goal))
    if 0 < task.duration < task.motion_time() - 1e-9:
        raise f.error("duration", f"is shorter than the {task.motion_time():.1f} s the path "
                      "takes at this speed", task.duration)
    if f.has("start_time"):
        t0 = f.float("start_time", lo=0.0, hi=task.total_duration())
        task = replace(task, start_time=t0)
    why = step_problem(task)
    if why:
        # The field that made the task this short or long: its start time, its duration,
        # else its path.
        key = ("start_time" if task.start_time > 0 and task.steps < 2 else "duration"
               if task.duration > 0 else "radius" if kind == "survey" else "goal")
        raise f.error(key, why, f.raw(key))
    return task


def step_problem(task: Task) -> str | None:
    """Why ``task`` has too few or too many control steps (one line), or None.

    The one rule for every task, wherever it comes from: a mission file, a
    Reconfigure request, or a mission flown at another control rate.
    """
    length = task.total_duration() - task.start_time
    if task.steps < 2:
        return f"gives fewer than two control steps ({length:g} s at dt {task.dt:g} s)"
    if task.steps > MAX_TASK_STEPS:
        return (f"gives {task.steps} control steps at dt {task.dt:g} s ({length:.4g} s: a path "
                f"of {task._path_length():.4g} m at {task.speed:g} m/s); a task may have at "
                f"most {MAX_TASK_STEPS}")
    return None


YAW_TOLERANCE = np.radians(5.0)  # rad


def check_continuity(previous: Task, task: Task, source: str | Path, index: int,
                     pos_tol: float = 0.5, yaw_tol: float = YAW_TOLERANCE) -> None:
    """Raise when ``task`` does not start where ``previous`` ended (pose jump)."""
    end, begin = previous.end_pose(), task.start_pose()
    gap = float(np.linalg.norm(end[:3] - begin[:3]))
    if gap > pos_tol:
        raise ConfigError(source, f"tasks[{index}]", f"starts {gap:.2f} m from where task "
                          f"{previous.name!r} ends {np.round(end[:3], 3).tolist()}",
                          task.name, True)
    dyaw = float(abs(wrap_angle(end[5] - begin[5])))
    if dyaw > yaw_tol:
        raise ConfigError(source, f"tasks[{index}]", f"starts with a heading "
                          f"{np.degrees(dyaw):.1f} deg away from the end of task "
                          f"{previous.name!r}", task.name, True)
