"""Missions: a vehicle file and a sequence of tasks, read from YAML.

Tasks chain: a transit or station keeping without ``start`` begins where the
previous task ends, and every task must begin within 0.5 m and 5° of the
previous end (a jump in the reference would be scored as tracking error).

A mission flies its *plan* (``core.plan``, written by ``auv-reconfig plan``): the
``plan`` block gives its budget and file, ``search_rate_hz`` the rate every
search flies the tasks at (the plan's and the live refinements'; default the
mission's ``control_rate_hz``). A task's ``tolerance`` (m, default the
mission's ``tolerance``, default 0.1 m, the study's lost-control rule) is the
tracking RMS above which the mission is called degraded::

    search_rate_hz: 20.0
    tolerance: 0.03
    plan: {file: ../plans/tidal_turbine.yaml, population: 64, generations: 40,
           ensemble: 8, restarts: 3}

A mission may schedule thruster faults (a test of the vehicle's fault
handling; the supervisor injects them into the simulated plant)::

    faults:
      - {task: survey, time: 20.0, thruster: bow_vertical, kind: dead}
      - {task: hub_hover, time: 5.0, thruster: stern_port, kind: efficiency, value: 0.4}
      - {task: transit, time: 30.0, thruster: stern_vertical, kind: stuck_at,
         azimuth_deg: 0.0, elevation_deg: 60.0}
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import defaults
from .faults import ScheduledFault, parse_fault
from .plan import PlanBudget, load_plan_budget
from .schema import ConfigError, Fields, load_yaml
from .settings import BUDGET_LIMITS, LOST_RMS, OptimizerSettings
from .tasks import POSITION_LIMIT, Task, check_continuity, load_task
from .vehicle import Vehicle, load_vehicle

_MISSION_FIELDS = {"name", "description", "vehicle", "control_rate_hz", "search_rate_hz",
                   "turbine", "optimizer", "plan", "tolerance", "tasks", "faults"}
_FAULT_FIELDS = {"task", "time", "thruster", "kind", "value", "azimuth_deg", "elevation_deg"}
_OPTIMIZER_FIELDS = {"population", "generations", "deadline", "seed"}
_TURBINE_FIELDS = {"hub", "rotor_radius", "axis_deg", "seabed_depth"}


@dataclass(frozen=True)
class Mission:
    """A loaded mission: its vehicle, its tasks in order, and metadata."""

    name: str
    vehicle: Vehicle
    tasks: tuple[Task, ...]
    budget: OptimizerSettings  # what the supervisor asks for at each task change
    source: str
    vehicle_path: str
    turbine: dict[str, float | list[float]] = field(default_factory=dict)
    faults: tuple[ScheduledFault, ...] = ()  # in the order given
    search_rate_hz: float = 20.0  # the rate every search flies the tasks at
    plan_budget: PlanBudget | None = None
    plan_file: str | None = None  # as written in the file (relative to it), or None
    tolerances: dict[str, float] = field(default_factory=dict)  # task name -> RMS tolerance, m

    def task(self, name: str) -> Task:
        """The task called ``name``."""
        for task in self.tasks:
            if task.name == name:
                return task
        known = ", ".join(t.name for t in self.tasks)
        raise KeyError(f"mission {self.name!r} has no task {name!r} (tasks: {known})")


def load_mission(path: str | Path, vehicle_path: str | Path | None = None) -> Mission:
    """Read and validate a mission file; ``vehicle_path`` overrides its ``vehicle``."""
    path = Path(path)
    f = Fields(load_yaml(path), path)
    f.reject_unknown(_MISSION_FIELDS)
    rate = f.float("control_rate_hz", 20.0, lo=1.0, hi=1000.0)
    if vehicle_path is None:
        vehicle_path = path.parent / f.str("vehicle")
    vehicle = load_vehicle(vehicle_path)
    budget = OptimizerSettings(deadline=10.0)
    if f.has("optimizer"):
        o = f.sub("optimizer")
        o.reject_unknown(_OPTIMIZER_FIELDS)
        # The one table of budget limits (settings.BUDGET_LIMITS), as for the CLI and service.
        values: dict[str, Any] = {  # an int or a float per field
            key: (o.int if BUDGET_LIMITS[key][0] is int else o.float)(
                key, default, lo=BUDGET_LIMITS[key][1], hi=BUDGET_LIMITS[key][2])
            for key, default in (("population", defaults.POPULATION),
                                 ("generations", defaults.GENERATIONS), ("deadline", 10.0),
                                 ("seed", 0))}
        budget = OptimizerSettings(**values)
    search_rate = f.float("search_rate_hz", rate, lo=1.0, hi=1000.0)
    plan_budget, plan_file = load_plan_budget(f.sub("plan", {}))
    default_tolerance = f.float("tolerance", LOST_RMS, lo=0.001, lo_open=False, hi=100.0)
    tolerances = {}
    tasks: list[Task] = []
    for i, tf in enumerate(f.items("tasks")):
        previous = tasks[-1] if tasks else None
        tolerance = tf.float("tolerance", default_tolerance, lo=0.001, hi=100.0)
        task = load_task(Fields({k: v for k, v in tf.data.items() if k != "tolerance"},
                                tf.source, tf.prefix), default_dt=1.0 / rate,
                         start=previous.end_pose()[:3] if previous else None)
        tolerances[task.name] = tolerance
        if previous is not None:
            check_continuity(previous, task, path, i)
        tasks.append(task)
    if not tasks:
        raise f.error("tasks", "needs at least one task", [])
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise f.error("tasks", "task names must be unique", names)
    turbine = load_turbine(f.sub("turbine", {}))
    faults = tuple(load_fault(ff, vehicle, tasks) for ff in f.items("faults", []))
    return Mission(name=f.str("name"), vehicle=vehicle, tasks=tuple(tasks), budget=budget,
                   source=str(path), vehicle_path=str(vehicle_path), turbine=turbine,
                   faults=faults, search_rate_hz=search_rate, plan_budget=plan_budget,
                   plan_file=plan_file, tolerances=tolerances)


def load_turbine(f: Fields) -> dict[str, float | list[float]]:
    """The ``turbine`` block (drawn in reports): hub (m, NED), rotor radius, axis, seabed."""
    f.reject_unknown(_TURBINE_FIELDS)
    out: dict[str, float | list[float]] = {}
    if f.has("hub"):
        out["hub"] = list(f.vector("hub", 3, lo=-POSITION_LIMIT, hi=POSITION_LIMIT))
    for key, lo, hi in (("rotor_radius", 0.0, 1000.0), ("axis_deg", -360.0, 360.0),
                        ("seabed_depth", 0.0, 11000.0)):
        if f.has(key):
            out[key] = f.float(key, lo=lo, hi=hi)
    return out


def load_fault(f: Fields, vehicle: Vehicle, tasks: Sequence[Task]) -> ScheduledFault:
    """One entry of a mission's ``faults`` list, checked against its vehicle and tasks."""
    f.reject_unknown(_FAULT_FIELDS)
    names = [t.name for t in tasks]
    task = f.str("task", choices=names)
    duration = tasks[names.index(task)].total_duration()
    at = f.float("time", lo=0.0, hi=duration)
    kind = f.str("kind")
    try:
        fault = parse_fault(vehicle.thrusters, f.str("thruster"), kind,
                            value=f.float("value", lo=0.0, hi=1.0) if f.has("value") else None,
                            azimuth_deg=f.float("azimuth_deg") if f.has("azimuth_deg") else None,
                            elevation_deg=(f.float("elevation_deg") if f.has("elevation_deg")
                                           else None), field=f.prefix)
    except ValueError as exc:
        raise ConfigError(f.source, "", str(exc)) from None
    return ScheduledFault(task, at, fault)
