"""Thruster faults: the model the plant and the rollout share, and a detector of them.

The detector sees only what a real vehicle measures.

Fault model, per thruster (``ThrusterHealth``):

* ``efficiency`` ε ∈ [0, 1]: the thrust follows ε·u instead of u (a fouled or
  damaged propeller, a weak motor; ε = 0 is a dead thruster);
* ``stuck``: the orientation servo is frozen, at the angles it had when it
  failed (``stuck``) or at given angles (``stuck_at``).

Detection (``FaultDetector``) compares what was commanded with what the
thruster-state feedback reports, never the simulator's ground truth:

* thrust: under the exact first-order lag the measured thrust obeys
  T_{k+1} = e T_k + (1 − e) ε u_k (e = e^{−dt/τ_T}), so every step with a
  commanded thrust of at least ``min_command`` gives one efficiency sample
  r_k = (T_{k+1} − e T_k) / ((1 − e) u_k). A thruster is declared degraded when
  the median of its last ``window`` samples falls below ``efficiency_threshold``
  (dead below ``dead_threshold``), with the median of the samples below the
  threshold as its efficiency; a later, lower estimate declares it again
  (weak, then dead). The median needs half the window to have changed: a fault
  under steady commands is declared within ``window`` control steps (tested);
* angle: while a servo's target is more than ``angle_tolerance`` away, the
  angle must move by at least a tenth of what the rate-limited servo model
  predicts; ``stuck_steps`` steps in a row without that is a stuck servo,
  declared at the measured angles.

The thresholds sit well outside the healthy spread (a ±10 % thrust-coefficient
uncertainty, sensor-free thrust feedback), so a healthy run never trips them
(tested on perturbed plants).
"""

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .tasks import Task
from .thrusters import ThrusterSet

KINDS = ("efficiency", "dead", "stuck", "stuck_at")
ANGLE_TOLERANCE = math.radians(2.0)  # a servo this far from its target must be moving


@dataclass(frozen=True)
class ThrusterFault:
    """One fault of one thruster; angles in rad (``stuck_at`` only)."""

    thruster: str
    kind: str
    efficiency: float = 1.0
    azimuth: float = math.nan
    elevation: float = math.nan

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind: must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind == "efficiency" and not (0.0 <= self.efficiency <= 1.0):
            raise ValueError(f"efficiency: must be in [0, 1] (0 = dead), got {self.efficiency}")
        if self.kind == "stuck_at" and not (math.isfinite(self.azimuth)
                                            and math.isfinite(self.elevation)):
            raise ValueError("stuck_at: needs finite azimuth and elevation, got "
                             f"{self.azimuth}, {self.elevation}")

    def describe(self) -> str:
        """One line: 'bow_vertical dead', 'stern_port at 50 % thrust', ..."""
        if self.kind == "dead" or (self.kind == "efficiency" and self.efficiency == 0.0):
            return f"{self.thruster} dead"
        if self.kind == "efficiency":
            return f"{self.thruster} at {self.efficiency:.0%} thrust"
        if self.kind == "stuck":
            return f"{self.thruster} servo stuck"
        return (f"{self.thruster} servo stuck at {math.degrees(self.azimuth):.1f} / "
                f"{math.degrees(self.elevation):.1f} deg")


@dataclass(frozen=True)
class ThrusterHealth:
    """Health of a thruster set: efficiencies (N,), stuck flags (N,) and stuck angles (N,)."""

    efficiency: np.ndarray
    stuck: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray
    faults: tuple[ThrusterFault, ...] = field(default=())

    @classmethod
    def healthy(cls, n: int) -> "ThrusterHealth":
        """Every thruster at full efficiency, servos free."""
        return cls(np.ones(n), np.zeros(n, dtype=bool), np.full(n, np.nan), np.full(n, np.nan))

    @classmethod
    def from_arrays(cls, efficiency: ArrayLike, stuck: ArrayLike, azimuth: ArrayLike,
                    elevation: ArrayLike) -> "ThrusterHealth":
        """Health from plain arrays (e.g. a Reconfigure request); ValueError when bad."""
        eff = np.asarray(efficiency, dtype=float)
        n = eff.size
        stuck = np.asarray(stuck, dtype=bool).reshape(-1)
        az = np.asarray(azimuth, dtype=float).reshape(-1)
        el = np.asarray(elevation, dtype=float).reshape(-1)
        if stuck.size != n or az.size != n or el.size != n:
            raise ValueError(f"health: efficiency, stuck and angles need {n} entries each")
        if not np.isfinite(eff).all() or np.any(eff < 0) or np.any(eff > 1):
            raise ValueError(f"health.efficiency: must be in [0, 1], got {eff.tolist()}")
        if np.any(stuck & ~(np.isfinite(az) & np.isfinite(el))):
            raise ValueError("health: a stuck thruster needs finite angles")
        return cls(eff, stuck, np.where(stuck, az, np.nan), np.where(stuck, el, np.nan))

    @property
    def n(self) -> int:
        """Number of thrusters."""
        return self.efficiency.size

    @property
    def any_fault(self) -> bool:
        """True when some thruster is degraded or stuck."""
        return bool(np.any(self.efficiency < 1.0) or np.any(self.stuck))

    @property
    def available(self) -> np.ndarray:
        """Mask of thrusters that still give thrust."""
        return self.efficiency > 0.0

    def with_fault(self, index: int, fault: ThrusterFault, azimuth: float,
                   elevation: float) -> "ThrusterHealth":
        """Health after ``fault`` hits thruster ``index`` whose angles are now (az, el) rad."""
        eff, stuck = self.efficiency.copy(), self.stuck.copy()
        az, el = self.azimuth.copy(), self.elevation.copy()
        if fault.kind == "dead":
            eff[index] = 0.0
        elif fault.kind == "efficiency":
            eff[index] = fault.efficiency
        else:
            stuck[index] = True
            az[index], el[index] = ((azimuth, elevation) if fault.kind == "stuck"
                                    else (fault.azimuth, fault.elevation))
        return ThrusterHealth(eff, stuck, az, el, self.faults + (fault,))

    def cleared(self, index: int) -> "ThrusterHealth":
        """Health with thruster ``index`` repaired."""
        eff, stuck = self.efficiency.copy(), self.stuck.copy()
        az, el = self.azimuth.copy(), self.elevation.copy()
        eff[index], stuck[index], az[index], el[index] = 1.0, False, np.nan, np.nan
        return replace(self, efficiency=eff, stuck=stuck, azimuth=az, elevation=el)

    def angles(self, azimuth: ArrayLike,
               elevation: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The angles the thrusters really have: stuck ones replaced by their stuck angles."""
        az = np.where(self.stuck, self.azimuth, azimuth)
        el = np.where(self.stuck, self.elevation, elevation)
        return az, el

    def to_dict(self, names: Iterable[str]) -> dict[str, dict[str, float | bool | None]]:
        """JSON-ready mapping by thruster name."""
        return {n: {"efficiency": float(self.efficiency[i]), "stuck": bool(self.stuck[i]),
                    "azimuth": None if not self.stuck[i] else float(self.azimuth[i]),
                    "elevation": None if not self.stuck[i] else float(self.elevation[i])}
                for i, n in enumerate(names)}


def parse_fault(thrusters: ThrusterSet, name: str, kind: str, value: object = None,
                azimuth_deg: object = None, elevation_deg: object = None, field: str = "fault",
                other_kinds: Sequence[str] = (), value_name: str = "value") -> ThrusterFault:
    """A ThrusterFault from user input, checked against the thruster set; ValueError if bad.

    ``other_kinds``: further words the caller accepts (named in the error, e.g. "clear");
    ``value_name``: what the caller's input calls the efficiency value.
    """
    if name not in thrusters.names:
        raise ValueError(f"{field}.thruster: no thruster {name!r} (thrusters: "
                         f"{', '.join(thrusters.names)})")
    if kind not in KINDS:
        raise ValueError(f"{field}.kind: must be one of {', '.join((*KINDS, *other_kinds))}, "
                         f"got {kind!r}")
    if kind == "efficiency":
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"{field}.{value_name}: the remaining thrust fraction must be a "
                             f"number in [0, 1], got {value!r}")
        return ThrusterFault(name, kind, efficiency=float(value))
    if kind == "stuck_at":
        i = thrusters.names.index(name)
        out = []
        for key, deg, lo, hi in (("azimuth_deg", azimuth_deg, thrusters.az_min[i],
                                  thrusters.az_max[i]),
                                 ("elevation_deg", elevation_deg, thrusters.el_min[i],
                                  thrusters.el_max[i])):
            if deg is None or isinstance(deg, bool) or not isinstance(deg, (int, float)) \
                    or not math.isfinite(deg):
                raise ValueError(f"{field}.{key}: stuck_at needs a finite angle in deg, got "
                                 f"{deg!r}")
            rad = math.radians(deg)
            if not lo - 1e-9 <= rad <= hi + 1e-9:
                raise ValueError(f"{field}.{key}: {deg:g} deg is outside the bounds of "
                                 f"thruster {name} [{math.degrees(lo):g}, "
                                 f"{math.degrees(hi):g}] deg")
            out.append(rad)
        return ThrusterFault(name, kind, azimuth=out[0], elevation=out[1])
    return ThrusterFault(name, kind, efficiency=0.0 if kind == "dead" else 1.0)


@dataclass(frozen=True)
class ScheduledFault:
    """A fault a mission injects: ``time`` s after ``task`` starts."""

    task: str
    time: float
    fault: ThrusterFault


def parse_fault_spec(text: str, thrusters: ThrusterSet) -> ScheduledFault:
    """``'<thruster>[=<kind>[:<value>]]@<task>:<seconds>'`` -> ScheduledFault (CLI ``--fault``).

    Kind defaults to ``dead``; ``=efficiency:0.4``, ``=stuck``, ``=stuck_at:<az>,<el>``
    (deg). E.g. ``bow_vertical@survey:20``, ``stern_port=efficiency:0.5@transit:10``.
    """
    head, at, where = str(text).partition("@")
    task, colon, seconds = where.rpartition(":")
    if not at or not colon or not task:
        raise ValueError(f"--fault: expected <thruster>[=<kind>[:<value>]]@<task>:<seconds>, "
                         f"got {text!r}")
    try:
        t = float(seconds)
    except ValueError:
        raise ValueError(f"--fault: time must be a number of seconds, got {seconds!r}") from None
    if not (math.isfinite(t) and t >= 0):
        raise ValueError(f"--fault: time must be >= 0 s, got {seconds!r}")
    name, eq, kind_value = head.partition("=")
    kind, _, value = kind_value.partition(":") if eq else ("dead", "", "")
    args: dict[str, Any] = {}
    if kind == "efficiency":
        try:
            args["value"] = float(value)
        except ValueError:
            raise ValueError(f"--fault: efficiency needs a fraction, got {value!r}") from None
    elif kind == "stuck_at":
        try:
            az, el = (float(v) for v in value.split(","))
        except ValueError:
            raise ValueError(f"--fault: stuck_at needs <azimuth>,<elevation> deg, got "
                             f"{value!r}") from None
        args.update(azimuth_deg=az, elevation_deg=el)
    return ScheduledFault(task, t, parse_fault(thrusters, name, kind, field="--fault", **args))


def check_schedule(scheduled: ScheduledFault, tasks: Sequence[Task],
                   field: str = "--fault") -> None:
    """Raise ValueError unless ``scheduled`` falls inside one of ``tasks`` (name and time).

    The rule of a mission file's ``faults`` entries (``mission.load_fault``) for a
    fault given on the command line: its task is flown, and its time within it.
    """
    names = [t.name for t in tasks]
    if scheduled.task not in names:
        raise ValueError(f"{field}: no task {scheduled.task!r} in this run (tasks: "
                         f"{', '.join(names)})")
    duration = tasks[names.index(scheduled.task)].total_duration()
    if not 0.0 <= scheduled.time <= duration:
        raise ValueError(f"{field}: time must be in [0, {duration:g}] s (task "
                         f"{scheduled.task!r}), got {scheduled.time:g}")


class FaultDetector:
    """Thruster faults from commanded vs measured thrust and angle (module docstring).

    Parameters
    ----------
    thrusters : ThrusterSet
    dt : float
        Control step, s.
    """

    def __init__(self, thrusters: ThrusterSet, dt: float, window: int = 10,
                 efficiency_threshold: float = 0.7, dead_threshold: float = 0.1,
                 min_command: float = 2.0, angle_tolerance: float = ANGLE_TOLERANCE,
                 stuck_steps: int = 5):
        n = thrusters.n
        self.thrusters = thrusters
        self.dt = float(dt)
        self.window = int(window)
        self.efficiency_threshold = float(efficiency_threshold)
        self.dead_threshold = float(dead_threshold)
        self.min_command = float(min_command)
        self.angle_tolerance = float(angle_tolerance)
        self.stuck_steps = int(stuck_steps)
        self.e = math.exp(-self.dt / thrusters.time_constant)
        self.servo_gain = 1.0 - math.exp(-self.dt / thrusters.servo_time_constant)
        self.servo_limit = thrusters.max_rate * self.dt
        self._ratio = np.full((self.window, n), np.nan)  # efficiency samples, NaN: none
        self._slot = 0
        self._enough = np.zeros(n, dtype=bool)  # scratch: thrusters with enough samples
        self._still = np.zeros(n, dtype=np.int64)
        self.declared = np.ones(n)  # efficiency declared so far (1: healthy)
        self.declared_stuck = np.zeros(n, dtype=bool)
        self.estimate = np.ones(n)
        self.steps = 0
        # thrust (N,) and angles with their targets (4, N) of the previous step
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the history (after a simulator reset)."""
        # The call self.__init__(...) makes, spelt so mypy accepts it (it flags instance access).
        type(self).__init__(self, self.thrusters, self.dt, self.window,
                            self.efficiency_threshold, self.dead_threshold, self.min_command,
                            self.angle_tolerance, self.stuck_steps)

    def update(self, command: ArrayLike | None, thrust: ArrayLike, azimuth: ArrayLike,
               elevation: ArrayLike, az_target: ArrayLike,
               el_target: ArrayLike) -> list[tuple[int, ThrusterFault]]:
        """Account one step; return the new detections as [(index, ThrusterFault)].

        ``command`` (N,) is the thrust command sent for the previous step,
        ``thrust`` (N,) the thrust measured now, angles (N,) rad measured now and
        their servo targets.
        """
        n = self.thrusters.n
        given = {"thrust": thrust, "azimuth": azimuth, "elevation": elevation,
                 "az_target": az_target, "el_target": el_target}
        if command is not None:
            given["command"] = command
        arrays = {}
        for name, value in given.items():
            try:
                a = np.ascontiguousarray(value, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name}: need {n} numbers, got {value!r} ({exc})") from None
            if a.shape != (n,):
                raise ValueError(f"{name}: need {n} values (one per thruster), got "
                                 f"{a.size if a.ndim else 1} (shape {a.shape})")
            arrays[name] = a
        thrust, az, el = arrays["thrust"], arrays["azimuth"], arrays["elevation"]
        angles = np.array([az, el, arrays["az_target"], arrays["el_target"]])
        found = []
        if self._prev is not None and command is not None:
            t_prev, angles_prev = self._prev
            u = arrays["command"]
            kernels.efficiency_samples(u, thrust, t_prev, self.e, self.min_command,
                                       self._ratio, self._slot, self.estimate, self._enough)
            self._slot = (self._slot + 1) % self.window
            for i in np.flatnonzero(self._enough & (self.estimate < self.efficiency_threshold)):
                low = self._ratio[:, i][self._ratio[:, i] < self.efficiency_threshold]
                eff = float(np.clip(np.median(low), 0.0, 1.0))
                if eff < self.dead_threshold:
                    eff = 0.0
                if eff > self.declared[i] - 0.15:
                    continue  # nothing new: already declared at (about) this efficiency
                self.declared[i] = eff
                fault = (ThrusterFault(self.thrusters.names[i], "dead", efficiency=0.0)
                         if eff == 0.0 else
                         ThrusterFault(self.thrusters.names[i], "efficiency",
                                       efficiency=round(eff, 2)))
                found.append((int(i), fault))
            kernels.stuck_count(az, el, angles_prev, self.servo_gain, self.servo_limit,
                                self.angle_tolerance, self._still)
            for i in np.flatnonzero((self._still >= self.stuck_steps) & ~self.declared_stuck):
                self.declared_stuck[i] = True
                found.append((int(i), ThrusterFault(self.thrusters.names[i], "stuck_at",
                                                    azimuth=float(az[i]),
                                                    elevation=float(el[i]))))
        self._prev = (thrust.copy(), angles)
        self.steps += 1
        return found
