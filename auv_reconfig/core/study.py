"""Design studies: a base mission and vehicle, axes to sweep, figures computed per point.

A study file (``config/studies/``) names a base mission (and optionally another
vehicle for it), the axes to sweep and what to compute at every point of their
grid::

    name: current_and_layout
    description: where to mount the stern pair, and in how strong a current
    mission: ../missions/tidal_turbine.yaml     # relative to this file
    vehicle: ../vehicles/rsm.yaml                # optional: instead of the mission's
    tasks: [survey, hub_hover]                   # optional: some of the mission's tasks
    seed: 2026                                   # the study seed
    budget:                                      # every point's search budget
      population: 24
      generations: 16
      ensemble: 4                                # K truth plants per candidate
      validate: corners                          # or none
      elite: 4
      adversarial: 2
      draws: 16                                  # random test plants besides the corners
    compute: [baseline, reconfigured, static, robustness]
    axes:
      current_speed: [0.1, 0.2, 0.3]             # m/s
      current_direction_deg: {start: 0, stop: 90, num: 3}
      uncertainty_scale: [0.5, 1.0]
      stern_x:                                   # a thruster-position axis, any name
        thrusters: [stern_port, stern_starboard]
        along: x                                 # x, y, z (body FRD) or outboard
        shift: [-0.1, 0.0, 0.1]                  # m
      seed: [0, 1]

Axes (values: a list, or ``{start, stop, num}`` for evenly spaced numbers,
both ends included):

``vehicle``
    vehicle files (relative to the study file): thruster count and layout;
    the mission's tasks are kept.
``<name>`` with ``thrusters``, ``along``, ``shift``
    those thrusters moved by ``shift`` m along body x, y or z, or ``outboard``
    (away from the centreline: +y for a starboard thruster, -y for a port one).
``current_speed``
    m/s: every task's horizontal current set to this speed, its direction kept
    (a task without current: toward north).
``current_direction_deg``
    heading the current flows toward, from north through east: every task's
    horizontal current turned to it, its speed kept.
``uncertainty_scale``
    factor on every half-width of the vehicle's uncertainty block (sensor
    noise included): how far the truth may be from the model.
``algorithm``, ``population``, ``generations``, ``ensemble``
    the optimiser and its budget.
``seed``
    replicates: any integers; they enter the point's key, and so its seed.

``compute``: ``baseline`` (the vehicle's fixed design flown as it is),
``reconfigured`` (the robust GA per task, ``optimizer.optimize``), ``static``
(the best single configuration for all the tasks, ``designs.optimize_static``),
``robustness`` (every design also scored on the held-out test set of
``designs.test_set``: every corner of the block plus ``draws`` random plants).

Points are the full grid of the axes, the first axis varying slowest. A
point's canonical key is its axis values as sorted JSON; its id the first 12
hex digits of the key's SHA-256 and its seed the first 31 bits of the SHA-256
of the study seed and the key. So a point's result depends on nothing but the
study and its own values: not on the order, the worker or the number of
workers that computed it.
"""

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .configuration import config_to_dict
from .designs import optimize_static, score_design, test_set
from .files import YAML_LIMIT, read_bytes
from .mission import load_mission
from .optimizer import optimize
from .schema import ConfigError, Fields, check_int, load_yaml
from .scoring import Scorer
from .settings import ALGORITHMS, BUDGET_LIMITS, VALIDATION, OptimizerSettings
from .uncertainty import SensorNoise, Uncertainty
from .vehicle import Vehicle

COMPUTE = ("baseline", "reconfigured", "static", "robustness")
DESIGNS = ("baseline", "reconfigured", "static")
SETTINGS_AXES = ("algorithm", "population", "generations", "ensemble")
AXES = ("vehicle", "current_speed", "current_direction_deg", "uncertainty_scale",
        *SETTINGS_AXES, "seed")
ALONG = ("x", "y", "z", "outboard")
MAX_POINTS = 100_000
# The uncertainty loader's bounds: a scaled block must stay a block the loader accepts.
_GROUP_MAX = 0.9
_CURRENT_ERROR_MAX = 2.0  # m/s
_STUDY_FIELDS = {"name", "description", "mission", "vehicle", "tasks", "seed", "budget",
                 "compute", "axes"}
_BUDGET_FIELDS = {"population", "generations", "ensemble", "algorithm", "validate", "elite",
                  "adversarial", "beta", "draws"}
_SHIFT_FIELDS = {"thrusters", "along", "shift"}
_RANGE_FIELDS = {"start", "stop", "num"}


@dataclass(frozen=True)
class Axis:
    """One swept axis: its name, kind (an ``AXES`` name or ``thruster_shift``) and values."""

    name: str
    kind: str
    values: tuple
    thrusters: tuple = ()
    along: str = ""

    @property
    def numeric(self) -> bool:
        """True when the values are numbers (plotted on a numeric axis)."""
        return self.kind not in ("vehicle", "algorithm")


@dataclass(frozen=True)
class Point:
    """One point of the grid: its axis values, canonical key, id and seed."""

    values: dict
    key: str
    id: str
    seed: int


@dataclass(frozen=True)
class PointProblem:
    """Everything a worker needs to compute one point (no file is read there)."""

    point: Point
    study_hash: str
    vehicle: Vehicle
    tasks: tuple
    settings: OptimizerSettings
    draws: int
    compute: tuple


@dataclass(frozen=True)
class Study:
    """A loaded, validated study file."""

    name: str
    description: str
    source: str
    mission_path: str
    vehicle_path: str  # "" for the mission's own vehicle
    tasks: tuple  # task names, () for all
    seed: int
    settings: OptimizerSettings  # the budget, before the settings axes
    draws: int
    compute: tuple
    axes: tuple
    files: dict = field(default_factory=dict)  # path as written: SHA-256 of its bytes
    missions: dict = field(default_factory=dict, compare=False, repr=False)

    @cached_property
    def study_hash(self) -> str:
        """Hash of what every point's result depends on besides its axis values."""
        common = {"seed": self.seed, "settings": dataclasses.asdict(self.settings),
                  "draws": self.draws, "compute": list(self.compute),
                  "tasks": list(self.tasks), "mission": self.mission_path,
                  "vehicle": self.vehicle_path, "files": self.files}
        return hashlib.sha256(canonical(common).encode()).hexdigest()[:16]

    @property
    def size(self) -> int:
        """Number of points of the grid."""
        return math.prod(len(a.values) for a in self.axes)

    def points(self) -> list[Point]:
        """Every point of the grid, the first axis varying slowest."""
        names = [a.name for a in self.axes]
        return [make_point(self.seed, dict(zip(names, combo, strict=True)))
                for combo in itertools.product(*(a.values for a in self.axes))]

    def axis(self, name: str) -> Axis:
        """The axis called ``name``."""
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(f"study {self.name!r} has no axis {name!r}")

    def problems(self) -> list[PointProblem]:
        """A PointProblem per point; ValueError naming the axis if a point is not valid."""
        return [resolve(self, p) for p in self.points()]


def canonical(data: object) -> str:
    """Canonical JSON text of ``data``: sorted keys, no spaces."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def point_seed(study_seed: int, key: str) -> int:
    """The GA seed of the point with canonical ``key``: 31 bits of SHA-256(study seed | key)."""
    digest = hashlib.sha256(f"{int(study_seed)}|{key}".encode()).digest()
    return int.from_bytes(digest[:4], "big") >> 1


def make_point(study_seed: int, values: Mapping[str, object]) -> Point:
    """The Point of axis ``values`` (name: canonical value) in a study of ``study_seed``."""
    key = canonical(values)
    return Point(values=dict(values), key=key,
                 id=hashlib.sha256(key.encode()).hexdigest()[:12],
                 seed=point_seed(study_seed, key))


# -- the file ------------------------------------------------------------------------------


def _number(v):
    # 12 significant digits: 0.1 + 0.2 from a range is the 0.3 a person wrote.
    return float(f"{float(v):.12g}")


def _values(f, key, kind, lo=None, hi=None, choices=None):
    """The values of axis ``key``: a list, or a {start, stop, num} range; no repeats."""
    raw = f.raw(key)
    name = f.name(key)
    if isinstance(raw, dict):
        if kind not in ("float", "int"):
            raise f.error(key, "takes a list of values, not a range", raw)
        r = Fields(raw, f.source, name)
        r.reject_unknown(_RANGE_FIELDS)
        num = r.int("num", lo=1, hi=10000)
        start, stop = r.float("start"), r.float("stop")
        raw = list(np.linspace(start, stop, num)) if num > 1 else [start]
        if kind == "int":
            if any(abs(v - round(v)) > 1e-9 for v in raw):
                raise f.error(key, "range must give integers", [_number(v) for v in raw])
            raw = [int(round(v)) for v in raw]
    if not isinstance(raw, list) or not raw:
        raise f.error(key, "must be a non-empty list of values (or {start, stop, num})", raw)
    out = []
    for i, v in enumerate(raw):
        item = f"{name}[{i}]"
        if kind == "float":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f.source, item, "must be a finite number", v, True)
            v = _number(v)
        elif kind == "int":
            v = check_int(v.item() if isinstance(v, np.generic) else v, f.source, item)
        elif not isinstance(v, str):
            raise ConfigError(f.source, item, "must be a string", v, True)
        if lo is not None and v < lo or hi is not None and v > hi:
            raise ConfigError(f.source, item, f"must be in [{lo}, {hi}]", v, True)
        if choices is not None and v not in choices:
            raise ConfigError(f.source, item, f"must be one of {', '.join(choices)}", v, True)
        if v in out:
            raise ConfigError(f.source, item, "is written twice", v, True)
        out.append(v)
    return tuple(out)


def _axis(f, key):
    name = f.name(key)
    if key == "vehicle":
        return Axis(key, key, _values(f, key, "str"))
    if key in ("current_speed",):
        return Axis(key, key, _values(f, key, "float", 0.0, 3.0))
    if key == "current_direction_deg":
        return Axis(key, key, _values(f, key, "float", -360.0, 360.0))
    if key == "uncertainty_scale":
        return Axis(key, key, _values(f, key, "float", 0.0, 10.0))
    if key == "algorithm":
        return Axis(key, key, _values(f, key, "str", choices=ALGORITHMS))
    if key in ("population", "generations", "ensemble"):
        _, lo, hi = BUDGET_LIMITS[key]
        return Axis(key, key, _values(f, key, "int", lo, hi))
    if key == "seed":
        return Axis(key, key, _values(f, key, "int", 0, 2**31 - 1))
    raw = f.raw(key)
    if not isinstance(raw, dict):
        raise f.error(key, f"is not a known axis (known: {', '.join(AXES)}); a thruster-position "
                      "axis is a mapping with thrusters, along and shift", raw)
    s = Fields(raw, f.source, name)
    s.reject_unknown(_SHIFT_FIELDS)
    thrusters = s.raw("thrusters")
    if (not isinstance(thrusters, list) or not thrusters
            or not all(isinstance(t, str) for t in thrusters)):
        raise s.error("thrusters", "must be a non-empty list of thruster names", thrusters)
    if len(set(thrusters)) != len(thrusters):
        raise s.error("thrusters", "names a thruster twice", thrusters)
    return Axis(key, "thruster_shift", _values(s, "shift", "float", -5.0, 5.0),
                thrusters=tuple(thrusters), along=s.str("along", choices=ALONG))


def _budget(f):
    b = f.sub("budget", {})
    b.reject_unknown(_BUDGET_FIELDS)
    kw = {}
    for key in ("population", "generations", "ensemble"):
        if b.has(key):
            _, lo, hi = BUDGET_LIMITS[key]
            kw[key] = b.int(key, lo=lo, hi=hi)
    if b.has("beta"):
        kw["beta"] = b.float("beta", lo=0.0, hi=100.0)
    for key in ("elite", "adversarial"):
        if b.has(key):
            kw[key] = b.int(key, lo=1 if key == "elite" else 0, hi=1000 if key == "elite" else 64)
    if b.has("algorithm"):
        kw["algorithm"] = b.str("algorithm", choices=ALGORITHMS)
    if b.has("validate"):
        kw["validate"] = b.str("validate", choices=VALIDATION)
    try:
        settings = OptimizerSettings(**kw)
    except ValueError as exc:
        raise ConfigError(f.source, "", f"budget.{exc}") from None
    return settings, b.int("draws", 16, lo=0, hi=1000)


def _digest(path):
    return hashlib.sha256(read_bytes(path, YAML_LIMIT, "YAML file")).hexdigest()[:16]


def load_study(path: str | Path) -> Study:
    """Read and validate a study file; its mission and vehicle files are loaded too.

    Raises ConfigError (a ValueError) naming the file, the field and the value.
    """
    path = Path(path)
    f = Fields(load_yaml(path), path)
    f.reject_unknown(_STUDY_FIELDS)
    name = f.str("name")
    if not name or not all(c.isalnum() or c in "-_." for c in name):
        raise f.error("name", "must be letters, digits, '-', '_' or '.'", name)
    settings, draws = _budget(f)
    compute = f.raw("compute", list(COMPUTE))
    if (not isinstance(compute, list) or not compute
            or any(c not in COMPUTE for c in compute)):
        raise f.error("compute", f"must be a non-empty list of {', '.join(COMPUTE)}", compute)
    if not set(compute) & set(DESIGNS):
        raise f.error("compute", f"needs at least one design ({', '.join(DESIGNS)})", compute)
    compute = tuple(c for c in COMPUTE if c in compute)
    axes_f = f.sub("axes", {})
    axes = tuple(_axis(axes_f, key) for key in axes_f.data)
    size = math.prod(len(a.values) for a in axes)
    if size > MAX_POINTS:
        raise f.error("axes", f"make {size} points, more than {MAX_POINTS}", size)
    if f.has("vehicle") and any(a.kind == "vehicle" for a in axes):
        raise f.error("vehicle", "and axes.vehicle both name the vehicle: give one",
                      f.raw("vehicle"))
    mission_rel = f.str("mission")
    mission_path = path.parent / mission_rel
    vehicles = [f.str("vehicle")] if f.has("vehicle") else [""]
    for a in axes:
        if a.kind == "vehicle":
            vehicles = list(a.values)
    missions, files = {}, {}
    for v in vehicles:
        vp = path.parent / v if v else None
        missions[v] = load_mission(mission_path, vehicle_path=vp)
        # Keyed as written, so that the hash does not depend on the working directory.
        files[f"vehicle {v}" if v else "the mission's vehicle"] = _digest(
            missions[v].vehicle_path)
    files[f"mission {mission_rel}"] = _digest(mission_path)
    tasks = f.raw("tasks", [])
    known = [t.name for t in next(iter(missions.values())).tasks]
    if not isinstance(tasks, list) or any(t not in known for t in tasks):
        raise f.error("tasks", f"must be a list of the mission's tasks ({', '.join(known)})",
                      tasks)
    if len(set(tasks)) != len(tasks):
        raise f.error("tasks", "names a task twice", tasks)
    study = Study(name=name, description=f.str("description", ""), source=str(path),
                  mission_path=mission_rel, vehicle_path=vehicles[0] if f.has("vehicle") else "",
                  tasks=tuple(tasks), seed=f.int("seed", 0, lo=0, hi=2**32 - 1),
                  settings=settings, draws=draws, compute=compute, axes=axes, files=files,
                  missions=missions)
    for a in axes:
        if a.kind == "thruster_shift":
            for v, m in missions.items():
                for t in a.thrusters:
                    if t not in m.vehicle.thrusters.names:
                        raise ConfigError(path, f"axes.{a.name}.thrusters",
                                          f"vehicle {m.vehicle.name!r}{f' ({v})' if v else ''} "
                                          f"has no thruster {t!r} (thrusters: "
                                          f"{', '.join(m.vehicle.thrusters.names)})")
    # Every point must be one the loaders would accept (a scaled block too wide, ...).
    for a in axes:
        if a.kind == "uncertainty_scale":
            for m in missions.values():
                for s in a.values:
                    try:
                        scaled_uncertainty(m.vehicle.uncertainty, s)
                    except ValueError as exc:
                        raise ConfigError(path, f"axes.{a.name}",
                                          f"{s:g} on vehicle {m.vehicle.name!r}: {exc}") from None
    return study


# -- a point's vehicle, tasks and settings -------------------------------------------------


def scaled_uncertainty(u: Uncertainty, scale: float) -> Uncertainty:
    """Block ``u`` with every half-width times ``scale``; ValueError if it gets too wide."""
    groups = {g: getattr(u, g) * scale for g in ("added_mass", "linear_damping",
                                                  "quadratic_damping", "mass",
                                                  "thrust_coefficient")}
    for g, v in groups.items():
        if v > _GROUP_MAX:
            raise ValueError(f"makes {g} ±{v:g}, above ±{_GROUP_MAX}")
    err = tuple(float(e) * scale for e in u.current_error)
    if max(err) > _CURRENT_ERROR_MAX:
        raise ValueError(f"makes current_error {list(err)} m/s, above {_CURRENT_ERROR_MAX}")
    n = u.sensor_noise
    noise = SensorNoise(n.position * scale, n.attitude * scale, n.velocity * scale,
                        n.angular_rate * scale)
    return dataclasses.replace(u, current_error=err, sensor_noise=noise, **groups)


def shifted_thrusters(vehicle: Vehicle, thrusters: Iterable[str], along: str,
                      shift: float) -> Vehicle:
    """``vehicle`` with the named thrusters moved by ``shift`` m along body ``along``."""
    ts = vehicle.thrusters
    pos = np.array(ts.positions, dtype=float)
    for name in thrusters:
        i = ts.names.index(name)
        if along == "outboard":
            pos[i, 1] += math.copysign(shift, pos[i, 1]) if pos[i, 1] != 0 else 0.0
        else:
            pos[i, "xyz".index(along)] += shift
    return dataclasses.replace(vehicle, thrusters=dataclasses.replace(ts, positions=pos))


def current(task_current: Sequence[float] | np.ndarray, speed: float | None = None,
            direction_deg: float | None = None) -> tuple[float, float, float]:
    """A task's current (NED, m/s) with its horizontal speed and/or heading replaced."""
    c = np.asarray(task_current, dtype=float)
    h = math.hypot(c[0], c[1])
    heading = math.atan2(c[1], c[0]) if h > 0 else 0.0
    if speed is not None:
        h = speed
    if direction_deg is not None:
        heading = math.radians(direction_deg)
    return (h * math.cos(heading), h * math.sin(heading), float(c[2]))


def resolve(study: Study, point: Point) -> PointProblem:
    """The PointProblem of ``point``: its vehicle, tasks and settings, built here."""
    v = point.values
    kinds = {a.name: a for a in study.axes}
    mission = study.missions[v["vehicle"] if "vehicle" in v else study.vehicle_path]
    vehicle = mission.vehicle
    for name, value in v.items():
        a = kinds[name]
        if a.kind == "thruster_shift":
            vehicle = shifted_thrusters(vehicle, a.thrusters, a.along, value)
        elif a.kind == "uncertainty_scale":
            vehicle = dataclasses.replace(
                vehicle, uncertainty=scaled_uncertainty(vehicle.uncertainty, value))
    tasks = [t for t in mission.tasks if not study.tasks or t.name in study.tasks]
    if "current_speed" in v or "current_direction_deg" in v:
        tasks = [dataclasses.replace(t, current=current(t.current, v.get("current_speed"),
                                                        v.get("current_direction_deg")))
                 for t in tasks]
    changes = {k: v[k] for k in SETTINGS_AXES if k in v}
    try:
        settings = dataclasses.replace(study.settings, seed=point.seed, **changes)
    except ValueError as exc:
        raise ValueError(f"{study.source}: point {point.key}: {exc}") from None
    return PointProblem(point=point, study_hash=study.study_hash, vehicle=vehicle,
                        tasks=tuple(tasks), settings=settings, draws=study.draws,
                        compute=study.compute)


# -- one point's figures -------------------------------------------------------------------


def plain(data: object) -> Any:
    """``data`` with numpy scalars and arrays as Python numbers and lists (JSON-ready)."""
    if isinstance(data, dict):
        return {str(k): plain(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [plain(v) for v in data]
    if isinstance(data, np.ndarray):
        return plain(data.tolist())
    if isinstance(data, np.bool_):
        return bool(data)
    if isinstance(data, np.integer):
        return int(data)
    if isinstance(data, np.floating):
        return float(data)
    return data


def _row(vehicle, task, config, settings, tests):
    """A design's figures on ``task``: nominal, and on the test set when there is one."""
    if tests is not None:
        row = score_design(vehicle, task, config, settings, tests)
    else:
        nom = Scorer(vehicle, task, dataclasses.replace(settings, ensemble=1)).fitness(
            config.to_vector()[None])[0]
        row = {"nominal_rms": nom.rms, "nominal_rms_bow": nom.rms_bow,
               "nominal_energy": nom.energy, "objective": nom.objective}
    row["configuration"] = config_to_dict(config)
    return row


def mission_figures(rows: Mapping[str, Mapping[str, Any]],
                    durations: Mapping[str, float]) -> dict[str, float]:
    """A design's mission figures from its per-task ``rows`` and task ``durations`` (s).

    ``objective``: sum of the tasks' nominal objectives; ``rms``: the mission's
    nominal RMS at the tracking point, sqrt(Σ rms² T / Σ T) (m); ``energy``:
    nominal mission energy (J). With a test set: ``test_mean_rms`` (the tasks'
    mean RMS over the test plants, weighted by duration, m), ``test_worst_rms``
    (the worst over tasks and plants, m), ``test_energy`` (mean over the plants,
    summed over tasks, J), ``lost`` (task-plant pairs on which control was lost).
    """
    t = np.array([durations[k] for k in rows])
    r = list(rows.values())
    rms = np.array([x["nominal_rms"] for x in r])
    out = {"objective": float(sum(x["objective"] for x in r)),
           "rms": float(np.sqrt(np.sum(rms**2 * t) / t.sum())),
           "energy": float(sum(x["nominal_energy"] for x in r))}
    if all("test_mean_rms" in x for x in r):
        out.update(test_mean_rms=float(np.sum(t * [x["test_mean_rms"] for x in r]) / t.sum()),
                   test_worst_rms=float(max(x["test_worst_rms"] for x in r)),
                   test_energy=float(sum(x["test_mean_energy"] for x in r)),
                   lost=int(sum(x["lost"] for x in r)))
    return out


def solve(problem: PointProblem) -> dict[str, Any]:
    """Compute one point (on a worker); returns its JSON-ready result.

    Deterministic: the result depends on ``problem`` alone (its settings carry
    the point's seed; the test set has its own fixed seed).
    """
    vehicle, tasks, settings = problem.vehicle, problem.tasks, problem.settings
    tests = test_set(vehicle, problem.draws) if "robustness" in problem.compute else None
    start = vehicle.baseline_configuration
    chosen, evaluations = {}, {}
    if "baseline" in problem.compute:
        chosen["baseline"] = {t.name: start for t in tasks}
    if "reconfigured" in problem.compute:
        runs = {t.name: optimize(vehicle, t, start, settings) for t in tasks}
        chosen["reconfigured"] = {k: r.best for k, r in runs.items()}
        evaluations["reconfigured"] = sum(r.evaluations for r in runs.values())
    if "static" in problem.compute:
        r = optimize_static(vehicle, tasks, start, settings)
        chosen["static"] = {t.name: r.best for t in tasks}
        evaluations["static"] = r.evaluations
    durations = {t.name: t.steps * t.dt for t in tasks}
    designs: dict[str, dict[str, Any]] = {}
    for d, configs in chosen.items():
        rows = {t.name: _row(vehicle, t, configs[t.name], settings, tests) for t in tasks}
        designs[d] = {"tasks": rows, "mission": mission_figures(rows, durations)}
        if d in evaluations:
            designs[d]["evaluations"] = evaluations[d]
    p = problem.point
    return plain({"id": p.id, "key": p.key, "axes": p.values, "seed": p.seed,
                  "study_hash": problem.study_hash, "vehicle": vehicle.name,
                  "tasks": [t.name for t in tasks],
                  "test_plants": tests.size if tests is not None else 0,
                  "designs": designs})


# -- across points -------------------------------------------------------------------------


def main_design(compute: Collection[str]) -> str:
    """The design a summary ranks points by: reconfigured, else static, else baseline."""
    return next(d for d in ("reconfigured", "static", "baseline") if d in compute)


def tracking_energy(compute: Collection[str]) -> tuple[str, str]:
    """The (tracking, energy) figure names of the Pareto front: on the test set if scored."""
    return ("test_mean_rms", "test_energy") if "robustness" in compute else ("rms", "energy")


def figure(result: Mapping[str, Any], design: str, name: str) -> float:
    """Mission figure ``name`` of ``design`` in a point's ``result`` (NaN if absent)."""
    d = result["designs"].get(design)
    return float(d["mission"].get(name, math.nan)) if d is not None else math.nan


def gain(result: Mapping[str, Any]) -> float:
    """Relative objective gain of per-task reconfiguration over the best static design."""
    r, s = figure(result, "reconfigured", "objective"), figure(result, "static", "objective")
    return 1.0 - r / s if s > 0 and math.isfinite(r) else math.nan


def pareto_front(xy: np.ndarray | Sequence[Sequence[float]]) -> list[int]:
    """Indices of the non-dominated rows of ``xy`` (n, 2), both minimised, sorted by x.

    A row is dominated when another is no worse in both and better in one;
    rows with a NaN are never on the front; of equal rows the first is kept.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    ok = np.flatnonzero(np.all(np.isfinite(xy), axis=1))
    order = ok[np.lexsort((ok, xy[ok, 1], xy[ok, 0]))]
    front, best_y = [], math.inf
    for i in order:
        if xy[i, 1] < best_y:
            front.append(int(i))
            best_y = xy[i, 1]
    return front


def sensitivity(results: Sequence[Mapping[str, Any]], axes: Iterable[Axis], design: str,
                name: str = "objective") -> dict[str, dict[str, Any]]:
    """Main effect of each axis on a figure: its median per axis value, over the points.

    Returns ``{axis name: {"values": [...], "median": [...], "min": [...],
    "max": [...], "count": [...], "effect": max median - min median}}``; points
    where the figure is not finite are left out.
    """
    out = {}
    for a in axes:
        med, lo, hi, count = [], [], [], []
        for value in a.values:
            found = [figure(r, design, name) for r in results
                     if r["axes"].get(a.name) == value]
            ys = np.array([y for y in found if math.isfinite(y)])
            count.append(int(ys.size))
            med.append(float(np.median(ys)) if ys.size else math.nan)
            lo.append(float(ys.min()) if ys.size else math.nan)
            hi.append(float(ys.max()) if ys.size else math.nan)
        finite = [m for m in med if math.isfinite(m)]
        out[a.name] = {"values": list(a.values), "median": med, "min": lo, "max": hi,
                       "count": count,
                       "effect": (max(finite) - min(finite)) if finite else math.nan}
    return out


def best_points(results: Sequence[dict[str, Any]], design: str,
                names: Iterable[str] = ("objective", "rms", "energy", "test_worst_rms",
                                        "lost")) -> dict[str, dict[str, Any]]:
    """For each figure in ``names`` (lower is better), the point whose ``design`` has the least.

    Returns ``{figure: result}``; a figure no point has is left out. Ties go to
    the earlier point (``results`` in grid order).
    """
    out = {}
    for n in names:
        vals = [(figure(r, design, n), i) for i, r in enumerate(results)]
        vals = [(v, i) for v, i in vals if math.isfinite(v)]
        if vals:
            out[n] = results[min(vals)[1]]
    return out
