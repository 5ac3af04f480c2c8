"""The mission plan: every configuration a mission may fly, computed before departure.

A search that must fit in the wall-clock window a flying task leaves cannot give
the study's quality on a vehicle's computer (nor on two shared cores): its
budget shrinks with the real-time factor and the machine's load. So the
expensive search happens before the mission, where it may use every core and
a cluster, and the mission flies its result:

* per task, the **planned configuration**: the robust GA of
  ``optimizer.optimize`` at the plan budget (population, generations, K truth
  plants — the study's, ``auv-reconfig results``) from the vehicle's baseline,
  best of ``restarts`` seeds by the study's selection score (its own plants
  plus every corner of the uncertainty block, ``designs.selection_plants``),
  searched at the mission's ``search_rate_hz``;
* per task and thruster, two **contingencies** over the healthy thrusters: the
  thruster dead, and its servo stuck at the planned angles (the GA holds the
  stuck thruster's angles, or ignores the dead one's, and flies every candidate
  with that health), each warm-started from the planned configuration and
  keeping its tracking point (a contingency applied while the task flies
  must not move the point the task's reference is for); a thruster on a
  fixed mount has only the first;
* for every entry, its figures on the held-out test set
  (``designs.test_set``) at the rate the mission flies (``flight_rate_hz``).

Every search is one job; jobs are independent and deterministic (their seeds
come from the plan budget), so one worker or many give the same plan bit for
bit. The plan records fingerprints of what it was computed for — the mission's
tasks, the vehicle's model and the budget — so a mission refuses a plan made
for something else, naming what differs.

The plan file is YAML (``plan_document`` / ``load_plan``): the exact genomes
(floats written in their shortest round-trip form) and, for people, the angles
in degrees, the gains and the figures.
"""

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from . import defaults
from .configuration import PropulsionConfig, check_configuration, config_to_dict, genome_size
from .faults import ThrusterFault, ThrusterHealth
from .files import write_atomic
from .schema import ConfigError, Fields, load_yaml
from .settings import BUDGET_LIMITS, OptimizerSettings
from .tasks import Task
from .vehicle import Vehicle

FORMAT = 2  # bump when what a plan means changes (its entries are then recomputed)
KINDS = ("plan", "dead", "stuck")  # the planned configuration and the two contingencies
CONTINGENCIES = KINDS[1:]
# An entry's test-set figures (``designs.score_design``'s; the study's extra columns stay out
# of a plan file, so that the shipped plans are what ``solve`` computes).
TEST_FIGURES = ("nominal_rms", "nominal_rms_bow", "nominal_energy", "objective",
                "test_mean_rms", "test_worst_rms", "test_worst_rms_bow", "test_mean_energy",
                "test_plants", "lost", "lost_control")
_PLAN_FIELDS = {"file", "population", "generations", "ensemble", "restarts",
                "contingency_restarts", "seed", "draws"}


@dataclass(frozen=True)
class PlanBudget:
    """What the plan's searches get: the study's budget by default.

    ``restarts`` seeds (``seed``, ``seed`` + 1, ...) per planned configuration,
    ``contingency_restarts`` per contingency; ``draws`` random test plants
    besides the corners of the uncertainty block.
    """

    population: int = defaults.POPULATION
    generations: int = defaults.GENERATIONS
    ensemble: int = 8
    restarts: int = 3
    contingency_restarts: int = 1
    seed: int = 0
    draws: int = 32

    def __post_init__(self) -> None:
        OptimizerSettings(population=self.population, generations=self.generations,
                          ensemble=self.ensemble, seed=self.seed)  # ValueError naming the field
        for name, lo, hi in (("restarts", 1, 20), ("contingency_restarts", 1, 20),
                             ("draws", 0, 1000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}: must be an integer in [{lo}, {hi}], got {v!r}")

    def settings(self, restart: int) -> OptimizerSettings:
        """The robust GA settings of restart number ``restart``."""
        return OptimizerSettings(population=self.population, generations=self.generations,
                                 ensemble=self.ensemble, seed=self.seed + restart)


def load_plan_budget(f: Fields) -> tuple[PlanBudget, str | None]:
    """The mission file's ``plan`` block (``Fields``): (PlanBudget, file or None)."""
    f.reject_unknown(_PLAN_FIELDS)
    d = PlanBudget()
    kw = {}
    for key in ("population", "generations", "ensemble", "seed"):
        _, lo, hi = BUDGET_LIMITS[key]
        kw[key] = f.int(key, getattr(d, key), lo=lo, hi=hi)
    kw["restarts"] = f.int("restarts", d.restarts, lo=1, hi=20)
    kw["contingency_restarts"] = f.int("contingency_restarts", d.contingency_restarts, lo=1,
                                       hi=20)
    kw["draws"] = f.int("draws", d.draws, lo=0, hi=1000)
    return PlanBudget(**kw), (f.str("file") if f.has("file") else None)


# -- what a plan is computed for ----------------------------------------------------------


class _MissionLike(Protocol):
    """What this module reads of a ``mission.Mission`` (whose module imports this one)."""

    @property
    def name(self) -> str: ...

    @property
    def vehicle(self) -> Vehicle: ...

    @property
    def tasks(self) -> Sequence[Task]: ...

    @property
    def source(self) -> str: ...

    @property
    def search_rate_hz(self) -> float: ...

    @property
    def plan_budget(self) -> PlanBudget | None: ...

    @property
    def plan_file(self) -> str | None: ...

    def task(self, name: str) -> Task: ...


def search_tasks(mission: _MissionLike) -> tuple[Task, ...]:
    """The mission's tasks at its search rate (what every plan and refinement search flies)."""
    dt = 1.0 / mission.search_rate_hz
    return tuple(dataclasses.replace(t, dt=dt) for t in mission.tasks)


def _sha(obj):
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=_json).encode()).hexdigest()


def _json(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(type(v).__name__)


def _task_doc(task):
    d = dataclasses.asdict(task)
    d.pop("source", None)
    return d


def fingerprints(mission: _MissionLike, budget: PlanBudget) -> dict[str, str]:
    """{'mission', 'vehicle', 'budget', 'key'}: SHA-256 hex digests of what a plan depends on.

    mission: the tasks as the searches fly them (search rate included); vehicle:
    every number a rollout reads, its uncertainty block, thruster names and the
    baseline configuration the searches start from; budget: the plan budget, the
    format and the fixed seeds of the selection and test plants.
    """
    from .designs import SELECT_SEED, TEST_SEED
    from .packs import problem_arrays

    v = mission.vehicle
    h = hashlib.sha256()
    for a in problem_arrays(v):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    h.update(_sha({"uncertainty": dataclasses.asdict(v.uncertainty),
                   "thrusters": list(v.thrusters.names),
                   "baseline": v.baseline_configuration.to_vector()}).encode())
    out = {"mission": _sha({"tasks": [_task_doc(t) for t in search_tasks(mission)]}),
           "vehicle": h.hexdigest(),
           "budget": _sha({"budget": dataclasses.asdict(budget), "format": FORMAT,
                           "select_seed": SELECT_SEED, "test_seed": TEST_SEED})}
    out["key"] = _sha(out)
    return out


# -- the jobs -----------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanJob:
    """One search of a plan: a task's planned configuration or one of its contingencies."""

    task: str
    kind: str  # one of KINDS
    thruster: str = ""
    restart: int = 0

    @property
    def name(self) -> str:
        """'survey', 'survey/stern_port/dead', with '#<restart>' when it is not the first."""
        base = self.task if self.kind == "plan" else f"{self.task}/{self.thruster}/{self.kind}"
        return base if self.restart == 0 else f"{base}#{self.restart}"


def planned_jobs(mission: _MissionLike, budget: PlanBudget) -> list[PlanJob]:
    """The first stage: every task's planned configuration, each of its restarts."""
    return [PlanJob(t.name, "plan", restart=r) for t in mission.tasks
            for r in range(budget.restarts)]


def contingency_kinds(vehicle: Vehicle, thruster: str) -> tuple[str, ...]:
    """The contingencies a thruster needs: 'dead', and 'stuck' when it has a servo."""
    t = vehicle.thrusters
    i = t.names.index(thruster)
    servo = t.az_max[i] > t.az_min[i] or t.el_max[i] > t.el_min[i]
    return CONTINGENCIES if servo else CONTINGENCIES[:1]


def contingency_jobs(mission: _MissionLike, budget: PlanBudget) -> list[PlanJob]:
    """The second stage (it needs the first's answers): every task x thruster x kind.

    A thruster on a fixed mount (no servo: its angle ranges are single values)
    cannot be stuck anywhere but where it is: only its 'dead' contingency.
    """
    v = mission.vehicle
    return [PlanJob(t.name, kind, name, r) for t in mission.tasks
            for name in v.thrusters.names for kind in contingency_kinds(v, name)
            for r in range(budget.contingency_restarts)]


def contingency_health(vehicle: Vehicle, planned: PropulsionConfig, thruster: str, kind: str
                       ) -> ThrusterHealth:
    """ThrusterHealth of a contingency: ``thruster`` dead, or stuck at ``planned``'s angles."""
    t = vehicle.thrusters
    i = t.names.index(thruster)
    az, el = t.clip_angles(planned.azimuth, planned.elevation)
    fault = ThrusterFault(thruster, "dead", efficiency=0.0) if kind == "dead" else \
        ThrusterFault(thruster, "stuck_at", azimuth=float(az[i]), elevation=float(el[i]))
    return ThrusterHealth.healthy(t.n).with_fault(i, fault, float(az[i]), float(el[i]))


@dataclass(frozen=True)
class PlanProblem:
    """Everything one job needs (picklable: what a Dask worker receives)."""

    job: PlanJob
    vehicle: Vehicle
    task: Task  # at the search rate
    flight_task: Task  # at the flight rate, for the test-set figures
    budget: PlanBudget
    start: PropulsionConfig  # the warm start: the baseline, or the planned configuration
    health: ThrusterHealth | None = None


def problem(mission: _MissionLike, budget: PlanBudget, job: PlanJob, flight_rate_hz: float,
            planned: PropulsionConfig | None = None) -> PlanProblem:
    """The PlanProblem of ``job`` (``planned``: the task's planned configuration, stage 2)."""
    vehicle = mission.vehicle
    task = {t.name: t for t in search_tasks(mission)}[job.task]
    flight = dataclasses.replace(mission.task(job.task), dt=1.0 / flight_rate_hz)
    if job.kind == "plan":
        return PlanProblem(job, vehicle, task, flight, budget, vehicle.baseline_configuration)
    if planned is None:
        raise ValueError(f"{job.name}: a contingency needs the task's planned configuration")
    return PlanProblem(job, vehicle, task, flight, budget, planned,
                       contingency_health(vehicle, planned, job.thruster, job.kind))


def solve(p: PlanProblem) -> dict[str, Any]:
    """Run one job: its search, selection score and test-set figures (a JSON-ready dict).

    Deterministic: the result depends on ``p`` alone.
    """
    from .designs import held, score_design, selection_plants, test_set
    from .optimizer import optimize
    from .scoring import Scorer

    settings = p.budget.settings(p.job.restart)
    searched = p.vehicle if p.job.kind == "plan" else held(p.vehicle, p.start,
                                                          "tracking_point")
    result = optimize(searched, p.task, p.start, settings, health=p.health)
    assert result.best_ensemble is not None  # optimize always scores its answer's ensemble
    best = result.best
    selector = selection_plants(p.vehicle, settings)
    score = Scorer(p.vehicle, p.task, settings, ensemble=selector, health=p.health)
    selection = score.ensemble_fitness(best.to_vector()[None])[0]
    tests = test_set(p.vehicle, p.budget.draws)
    figures = score_design(p.vehicle, p.flight_task, best, settings, tests, health=p.health)
    figures = {k: v for k, v in figures.items() if k in TEST_FIGURES}
    return {"job": p.job.name, "genome": [float(v) for v in best.to_vector()],
            "selection": float(selection.objective),
            "search": dataclasses.asdict(result.best_ensemble),
            "generations": int(result.generations_done),
            "evaluations": int(result.evaluations), "test": figures}


def best_restart(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The result of lowest selection score among a job's restarts (the first on ties)."""
    return min(results, key=lambda r: (r["selection"], results.index(r)))


# -- the plan -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Entry:
    """One configuration of the plan with its figures (``test``: ``designs.score_design``).

    ``genome`` is the searched vector exactly as scored (ki as ki / (kp kd));
    ``config`` is made from it (``PropulsionConfig.from_vector``), and its own
    ``to_vector`` may differ from it in the last bit of a ki ratio.
    """

    config: PropulsionConfig
    selection: float  # objective on the selection plants (its own search's rate)
    test: dict[str, Any]
    search: dict[str, Any] = field(default_factory=dict)
    generations: int = 0
    restarts: int = 1
    restart: int = 0  # the restart that won (its seed: the budget's seed + this)
    genome: tuple[float, ...] = ()


@dataclass(frozen=True)
class Plan:
    """A mission plan (module docstring): planned entries and contingencies per task."""

    mission: str
    vehicle: str
    thrusters: tuple[str, ...]
    fingerprints: dict[str, str]
    budget: PlanBudget
    search_rate_hz: float
    flight_rate_hz: float
    tasks: dict[str, Entry]  # task name -> Entry
    contingencies: dict[tuple[str, str, str], Entry]  # (task, thruster, kind) -> Entry
    source: str = ""

    def configuration(self, task: str) -> PropulsionConfig:
        """The planned configuration of ``task``."""
        return self.tasks[task].config

    def contingency(self, task: str, thruster: str, kind: str) -> PropulsionConfig:
        """The contingency of ``task`` for ``thruster`` ``kind`` ('dead' or 'stuck')."""
        return self.contingencies[(task, thruster, kind)].config

    def entry(self, task: str, thruster: str | None = None, kind: str = "plan") -> Entry:
        """The Entry of a task's planned configuration or of one of its contingencies."""
        if kind == "plan":
            return self.tasks[task]
        if thruster is None:  # no such key: what the lookup below would raise
            raise KeyError((task, thruster, kind))
        return self.contingencies[(task, thruster, kind)]


def assemble(mission: _MissionLike, budget: PlanBudget, flight_rate_hz: float,
             results: Mapping[str, dict[str, Any]]) -> Plan:
    """The Plan from every job's result (``results``: job name -> result dict)."""
    n = mission.vehicle.thrusters.n

    def entry(job, name, restarts):
        runs = [results[dataclasses.replace(job, restart=r).name] for r in range(restarts)]
        r = best_restart(runs)
        return Entry(PropulsionConfig.from_vector(np.array(r["genome"]), n, name=name),
                     r["selection"], r["test"], r["search"], r["generations"], restarts,
                     runs.index(r), tuple(r["genome"]))

    tasks = {t.name: entry(PlanJob(t.name, "plan"), f"plan_{t.name}", budget.restarts)
             for t in mission.tasks}
    cont = {}
    for job in contingency_jobs(mission, budget):
        if job.restart == 0:
            cont[(job.task, job.thruster, job.kind)] = entry(
                job, f"plan_{job.task}_{job.thruster}_{job.kind}", budget.contingency_restarts)
    return Plan(mission.name, mission.vehicle.name, tuple(mission.vehicle.thrusters.names),
                fingerprints(mission, budget), budget, float(mission.search_rate_hz),
                float(flight_rate_hz), tasks, cont)


def compute_plan(mission: _MissionLike, budget: PlanBudget, flight_rate_hz: float,
                 run_jobs: Callable[[list[PlanProblem]], Iterable[dict[str, Any]]] | None = None,
                 progress: Callable[[int, int], object] | None = None) -> Plan:
    """Compute the whole plan: stage 1, then stage 2 from its answers.

    ``run_jobs(problems) -> list of results`` runs jobs (default: one after the
    other in this process; ``app.plan`` passes Dask); ``progress(done, total)``.
    """
    run_jobs = run_jobs or (lambda problems: [solve(p) for p in problems])
    stage1 = planned_jobs(mission, budget)
    stage2 = contingency_jobs(mission, budget)
    total = len(stage1) + len(stage2)
    results = {}
    for r in run_jobs([problem(mission, budget, j, flight_rate_hz) for j in stage1]):
        results[r["job"]] = r
    if progress:
        progress(len(results), total)
    planned = assemble_planned(mission, budget, results)
    for r in run_jobs([problem(mission, budget, j, flight_rate_hz, planned[j.task])
                       for j in stage2]):
        results[r["job"]] = r
    if progress:
        progress(len(results), total)
    return assemble(mission, budget, flight_rate_hz, results)


def assemble_planned(mission: _MissionLike, budget: PlanBudget,
                     results: Mapping[str, dict[str, Any]]) -> dict[str, PropulsionConfig]:
    """{task: planned PropulsionConfig} from the first stage's results."""
    n = mission.vehicle.thrusters.n
    out = {}
    for t in mission.tasks:
        runs = [results[PlanJob(t.name, "plan", restart=r).name]
                for r in range(budget.restarts)]
        out[t.name] = PropulsionConfig.from_vector(np.array(best_restart(runs)["genome"]), n,
                                                   name=f"plan_{t.name}")
    return out


# -- the file -----------------------------------------------------------------------------


def _entry_doc(e):
    c = config_to_dict(e.config)
    return {"genome": [float(v) for v in e.genome],
            "azimuth_deg": c["azimuth_deg"], "elevation_deg": c["elevation_deg"],
            "kp": [round(v, 4) for v in c["kp"]], "kd": [round(v, 4) for v in c["kd"]],
            "ki": [round(v, 4) for v in c["ki"]],
            "tracking_point": [round(v, 4) for v in c["tracking_point"]],
            "selection_objective": e.selection, "generations": e.generations,
            "restarts": e.restarts, "restart": e.restart, "search": e.search, "test": e.test}


def plan_document(plan: Plan) -> dict[str, Any]:
    """The YAML-ready mapping of ``plan`` (``load_plan`` reads it)."""
    return {
        "format": FORMAT, "mission": plan.mission, "vehicle": plan.vehicle,
        "thrusters": list(plan.thrusters), "fingerprints": dict(plan.fingerprints),
        "budget": dataclasses.asdict(plan.budget), "search_rate_hz": plan.search_rate_hz,
        "flight_rate_hz": plan.flight_rate_hz,
        "tasks": {name: {**_entry_doc(e), "contingencies": {
            thr: {kind: _entry_doc(plan.contingencies[(name, thr, kind)])
                  for kind in CONTINGENCIES if (name, thr, kind) in plan.contingencies}
            for thr in plan.thrusters}} for name, e in plan.tasks.items()},
    }


HEADER = ("# Mission plan written by `auv-reconfig plan`: computed, not edited by hand.\n"
          "# Every genome is exact (radians; ki as ki / (kp kd)); the degrees, gains and\n"
          "# figures beside it are for reading. `fingerprints` say what it was computed for.\n")


def write_plan(plan: Plan, path: str | Path) -> None:
    """Write ``plan`` to ``path`` (YAML, atomically)."""
    import yaml

    write_atomic(path, HEADER + yaml.safe_dump(plan_document(plan), sort_keys=False, width=100))


def _read_entry(f, vehicle, name):
    n = vehicle.thrusters.n
    genome = f.vector("genome", genome_size(n))
    config = PropulsionConfig.from_vector(np.array(genome), n, name=name)
    try:
        check_configuration(config, vehicle, source=f.source)
    except ConfigError as exc:
        raise ConfigError(f.source, f"{f.name('genome')} ({exc.field})",
                          str(exc).split(f"{exc.field}: ", 1)[-1]) from None
    test = f.raw("test")
    if not isinstance(test, dict) or not all(k in test for k in ("test_worst_rms", "lost")):
        raise f.error("test", "needs the test-set figures (test_worst_rms, lost, ...)")
    search = f.raw("search", {})
    restarts = f.int("restarts", 1, lo=1, hi=20)
    return Entry(config, f.float("selection_objective"), dict(test),
                 dict(search) if isinstance(search, dict) else {},
                 f.int("generations", 0, lo=0), restarts,
                 f.int("restart", 0, lo=0, hi=restarts - 1), tuple(float(v) for v in genome))


def read_plan(path: str | Path, vehicle: Vehicle) -> Plan:
    """Read a plan file for ``vehicle`` (structure and configurations checked; not its inputs)."""
    f = Fields(load_yaml(path), path)
    f.reject_unknown({"format", "mission", "vehicle", "thrusters", "fingerprints", "budget",
                      "search_rate_hz", "flight_rate_hz", "tasks"})
    fmt = f.int("format")
    if fmt != FORMAT:
        raise f.error("format", f"is plan format {fmt}; this version reads format {FORMAT} "
                      "(compute it again with auv-reconfig plan)", fmt)
    if f.str("vehicle") != vehicle.name:
        raise f.error("vehicle", f"was planned for another vehicle, not {vehicle.name!r}",
                      f.raw("vehicle"))
    thrusters = f.raw("thrusters")
    if list(thrusters or []) != list(vehicle.thrusters.names):
        raise f.error("thrusters", f"do not match the vehicle's {list(vehicle.thrusters.names)}",
                      thrusters)
    fp = f.sub("fingerprints")
    prints = {k: fp.str(k) for k in ("mission", "vehicle", "budget", "key")}
    b = f.sub("budget")
    budget, _ = load_plan_budget(b)
    tasks, cont = {}, {}
    tf = f.sub("tasks")
    for name in list(tf.data):
        t = tf.sub(name)
        tasks[name] = _read_entry(t, vehicle, f"plan_{name}")
        cf = t.sub("contingencies")
        for thr in vehicle.thrusters.names:
            if not cf.has(thr):
                raise cf.error(thr, "is missing: the plan needs a contingency for every "
                               "thruster of every task")
            kf = cf.sub(thr)
            kf.reject_unknown(set(CONTINGENCIES))
            for kind in contingency_kinds(vehicle, thr):
                if not kf.has(kind):
                    raise kf.error(kind, f"is missing: no {kind} contingency for {thr}")
                cont[(name, thr, kind)] = _read_entry(kf.sub(kind), vehicle,
                                                      f"plan_{name}_{thr}_{kind}")
    return Plan(f.str("mission"), vehicle.name, tuple(vehicle.thrusters.names), prints, budget,
                f.float("search_rate_hz", lo=1.0, hi=1000.0),
                f.float("flight_rate_hz", lo=1.0, hi=1000.0), tasks, cont, str(path))


def check_plan(plan: Plan, mission: _MissionLike, budget: PlanBudget) -> str | None:
    """Why ``plan`` is not the plan of ``mission`` at ``budget`` (one line), or None."""
    want = fingerprints(mission, budget)
    differ = [k for k in ("mission", "vehicle", "budget") if plan.fingerprints[k] != want[k]]
    if differ:
        what = {"mission": f"another mission (the tasks of {mission.name!r} differ)",
                "vehicle": f"another vehicle model (the {mission.vehicle.name!r} vehicle file "
                           "differs)",
                "budget": "another plan budget or format"}
        return ("was computed for " + " and ".join(what[k] for k in differ)
                + f": compute it again with auv-reconfig plan --mission {mission.source}")
    missing = [t.name for t in mission.tasks if t.name not in plan.tasks]
    if missing:
        return f"has no entry for task {missing[0]!r}"
    return None


def load_plan(path: str | Path, mission: _MissionLike, budget: PlanBudget | None = None
              ) -> Plan:
    """The plan at ``path``, checked against ``mission`` (and its plan budget); ConfigError."""
    budget = budget or mission.plan_budget
    plan = read_plan(path, mission.vehicle)
    assert budget is not None  # a Mission has one: load_mission always sets plan_budget
    why = check_plan(plan, mission, budget)
    if why:
        raise ConfigError(str(path), "", why)
    return plan


def default_plan_path(mission: _MissionLike) -> Path:
    """Where ``mission``'s plan lives: its ``plan.file``, else ``<stem>.plan.yaml`` beside it."""
    src = Path(mission.source)
    if mission.plan_file:
        p = Path(mission.plan_file)
        return Path(os.path.normpath(p if p.is_absolute() else src.parent / p))
    return src.with_name(f"{src.stem}.plan.yaml")


def summary_rows(plan: Plan) -> list[tuple[str, str, Entry]]:
    """(task, entry label, Entry) rows of the plan, for printing."""
    rows = []
    for name, e in plan.tasks.items():
        rows.append((name, "planned", e))
        for thr in plan.thrusters:
            for kind in CONTINGENCIES:
                if (name, thr, kind) in plan.contingencies:
                    rows.append((name, f"{thr} {kind}", plan.contingencies[(name, thr, kind)]))
    return rows

