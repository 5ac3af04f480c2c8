"""Designs to compare the per-task reconfiguration with, and their evaluation on unseen plants.

* ``gains_only``: a configuration's thruster angles held, its gains, integral
  gains and tracking point optimised (the fixed design with the best control
  the same method can find);
* ``optimize_static``: one configuration for the whole mission, the GA
  minimising the sum of the tasks' objectives (the best single static design,
  found with the same method and the same total budget as per-task
  reconfiguration: each candidate costs one rollout per task, so population ×
  generations candidates = the per-task runs' evaluations);
* ``optimize_joint``: one set of thruster angles for the whole mission with
  gains, integral gains and tracking point per task, searched together (the
  best a vehicle with fixed thrusters can do when it may switch gains per task;
  see its docstring for the formulation);
* ``test_set`` / ``score_design``: every corner of the vehicle's uncertainty
  block plus uniform random draws (with sensor noise) from a seed no search
  used, and a design's nominal and test-set figures on each task;
* ``stress_set`` / ``sweep``: plants beyond the design block (the vehicle's
  ``stress:`` block: wider parameter errors, a longer or shorter thrust lag,
  slower servos, more sensor noise), and one uncertainty axis at a time pushed
  out in steps, to find which axis breaks a design first. A task is flown as
  the mission flies it: the supervisor waits until the servos have turned the
  thrusters to the task's angles before the task starts (``sequencer``), so the
  angles hold from t = 0 and a slower servo costs time, not tracking
  (``slew_time``); a reconfigured design is also flown *without* waiting, its
  servos slewing from the previous task's angles as the task starts (the
  servo-rate axis acts there).
"""

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population
from pymoo.problems.static import StaticProblem

from . import ga, kernels
from .configuration import GENOME_EXTRA, PropulsionConfig, SearchBounds
from .faults import ThrusterHealth
from .objective import Fitness, lane_objectives
from .optimizer import OptimizationResult, optimize
from .scoring import Scorer, validating, worst_corners
from .settings import OptimizerSettings
from .tasks import Task
from .uncertainty import Ensemble, Perturbation, SensorNoise, corners, draw
from .vehicle import Vehicle

TEST_SEED = 424242  # the held-out draws' seed: no search uses it
SELECT_SEED = 515151  # the plants restarts are compared on (with the corners)
STRESS_SEED = 737373  # the stress set's seed: no search uses it either
STRESS_PERCENTILE = 95.0
# Axes of ``sweep``, in the order of the uncertainty block, and the levels: fractions of the
# stress block's extent on that axis (1: its edge; 2: twice as far out).
SWEEP_AXES = ("added_mass", "linear_damping", "quadratic_damping", "mass", "thrust_coefficient",
              "current_error", "sensor_noise", "thrust_time_constant", "servo_rate")
SWEEP_LEVELS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)
SWEEP_NOISE_SEEDS = 4
# The supervisor's default angle tolerance (rad): a task starts once every angle is this close.
SLEW_TOLERANCE = 0.0035


def held(vehicle: Vehicle, config: PropulsionConfig, genes: str = "angles") -> Vehicle:
    """``vehicle`` whose search bounds hold ``config``'s ``genes``.

    ``genes``: "angles" (every thruster's) or "tracking_point" (r_p: a
    configuration applied while a task flies must not move the point the task's
    reference is for).
    """
    n = vehicle.thrusters.n
    lower, upper = vehicle.search.lower.copy(), vehicle.search.upper.copy()
    x = config.to_vector()
    if genes == "angles":
        lower[:2 * n] = upper[:2 * n] = x[:2 * n]
    elif genes == "tracking_point":
        rp = slice(2 * n + 18, 2 * n + 21)
        lower[rp] = upper[rp] = x[rp]
    else:
        raise ValueError(f"genes: must be angles or tracking_point, got {genes!r}")
    return dataclasses.replace(vehicle, search=SearchBounds(lower=lower, upper=upper))


def gains_only(vehicle: Vehicle, task: Task, config: PropulsionConfig,
               settings: OptimizerSettings, **kwargs: Any) -> OptimizationResult:
    """Optimise ``config``'s gains and tracking point for ``task``, its angles held."""
    return optimize(held(vehicle, config), task, config, settings, **kwargs)


class _MissionScorer:
    """The sum of per-task robust objectives of genome rows (one Scorer per task)."""

    def __init__(self, vehicle, tasks, settings):
        self.scorers = [Scorer(vehicle, t, settings) for t in tasks]

    def objectives(self, x):
        parts = [s.objectives(x)[2] for s in self.scorers]
        return np.sum(parts, axis=0)

    def wide(self, x, vehicle):
        """Sum over tasks of the objective on each task's ensemble plus every corner."""
        cs = corners(vehicle.uncertainty, vehicle.thrusters.n)
        total = 0.0
        for s in self.scorers:
            judge = Ensemble.of((*s.ensemble.members, *cs), s.ensemble.noise)
            total = total + np.array([e.objective for e in s.ensemble_fitness(x, judge)])
        return total


def optimize_static(vehicle: Vehicle, tasks: Sequence[Task], current: PropulsionConfig,
                    settings: OptimizerSettings,
                    progress: Callable[[int, int, int, Fitness | None], object] | None = None
                    ) -> OptimizationResult:
    """One configuration for all ``tasks``: the GA on the sum of their objectives.

    The same operators, ensemble and validation as ``optimizer.optimize`` (no
    scenario augmentation: the corners enter through the final validation).
    Returns an OptimizationResult whose fitness fields are those of the first
    task (use ``score_design`` for per-task figures).
    """
    t0 = time.perf_counter()
    n = vehicle.thrusters.n
    scorer = _MissionScorer(vehicle, tasks, settings)
    space = ga.SearchSpace(vehicle.search, current.to_vector(), n)
    dim = int(space.free.sum())
    rng = np.random.default_rng(settings.seed)
    z0 = np.vstack([space.reduce(space.template[None]),
                    ga.latin_hypercube(space, settings.population - 1, rng)])
    problem = ga.problem(dim, space)
    algorithm = ga.algorithm(settings, problem, z0, settings.seed, settings.generations)
    archive_z, archive_f, history = [], [], []
    for generation in range(settings.generations):
        pop = algorithm.ask()
        z = pop.get("X")
        total = scorer.objectives(space.full(z))
        Evaluator().eval(StaticProblem(problem, F=total[:, None]), pop)
        algorithm.tell(infills=pop)
        archive_z.append(z)
        archive_f.append(total)
        history.append(float(np.min(np.concatenate(archive_f))))
        if progress is not None:
            progress(generation + 1, settings.generations, 0, None)
    all_z, all_f = np.vstack(archive_z), np.concatenate(archive_f)
    k = settings.elite if validating(settings, vehicle) else 1
    rows = np.vstack([space.template[None], space.full(ga.elite(all_z, all_f, k))])
    score = scorer.wide(rows, vehicle) if validating(settings, vehicle) else \
        scorer.objectives(rows)
    best_x = rows[int(np.argmin(score))]
    best = PropulsionConfig.from_vector(best_x, n, name="static_mission")
    fit = scorer.scorers[0].fitness(best_x[None])[0]
    return OptimizationResult(best=best, best_fitness=fit, current_fitness=fit,
                              generations_done=settings.generations,
                              evaluations=sum(s.evaluations for s in scorer.scorers),
                              wall_time=time.perf_counter() - t0, history=history,
                              best_ensemble=None, current_ensemble=None)


@dataclass
class JointResult:
    """What ``optimize_joint`` found: one configuration per task, all with the same angles."""

    configs: tuple[PropulsionConfig, ...]  # per task, in the tasks' order
    history: list[float] = field(default_factory=list)  # best summed J after each generation
    evaluations: int = 0  # candidate-task rollouts (each on the task's K plants)
    generations_done: int = 0
    wall_time: float = 0.0  # s


class _JointSpace(ga.SearchSpace):
    """Genes of a joint design: 2N shared angles, then the 21 other genes of every task.

    ``full(z)`` gives joint genomes; ``per_task`` their per-task genome rows.
    """

    def __init__(self, bounds, template, n, tasks):
        a = 2 * n
        self.n, self.tasks = n, tasks
        self.lower = np.r_[bounds.lower[:a], np.tile(bounds.lower[a:], tasks)]
        self.upper = np.r_[bounds.upper[:a], np.tile(bounds.upper[a:], tasks)]
        self.template = np.clip(template, self.lower, self.upper)
        self.free = self.upper > self.lower

    def joint(self, rows):
        """The joint genome of per-task genome rows (tasks, 2N + 21) sharing their angles."""
        a = 2 * self.n
        return np.r_[rows[0][:a], np.concatenate([r[a:] for r in rows])]

    def per_task(self, x):
        """Per-task genome rows of joint genomes ``x`` (P, D): list of (P, 2N + 21)."""
        a = 2 * self.n
        return [np.hstack([x[:, :a], x[:, a + t * GENOME_EXTRA:a + (t + 1) * GENOME_EXTRA]])
                for t in range(self.tasks)]


JOINT_SPREAD = 0.1  # σ of the joint search's first population around its starts, × each range


def optimize_joint(vehicle: Vehicle, tasks: Sequence[Task],
                   starts: Sequence[Sequence[PropulsionConfig]], settings: OptimizerSettings,
                   progress: Callable[[int, int, int, Fitness | None], object] | None = None,
                   spread: float | None = JOINT_SPREAD) -> JointResult:
    """One angle set for the mission and per-task gains, optimised together.

    Formulation: a joint genome, the 2N thruster angles shared by every task and
    the 21 other genes (K_p, K_d, K_i ratio, r_p) once per task; a candidate's
    objective is the sum over tasks of its robust objective on that task, each
    task flown with the shared angles and its own gains (so the per-task gain
    blocks are separable given the angles, and the angles are chosen knowing the
    gains will be re-tuned). The same GA operators, ensembles, scenario
    augmentation (each task's worst corners for the best so far join its plants)
    and final validation on every corner as ``optimizer.optimize``, and the
    static design's budget: ``population`` × ``generations`` candidates, each one
    rollout per task. The alternative, a GA over angles whose objective is a gain
    search per task, needs that whole budget for every angle candidate.

    ``starts`` are warm starts, each one configuration per task with the same
    angles (for example the static design's angles with per-task re-tuned gains):
    they seed the population, the rest of which is drawn around them (Gaussian
    steps of ``spread`` × each gene's range; None: a Latin hypercube over the whole
    box, which measured no better than the starts at the default budget), and they
    compete in the final choice, so the answer is never worse than the best of them
    on the selection score. Returns a JointResult.
    """
    t0 = time.perf_counter()
    n = vehicle.thrusters.n
    a = 2 * n
    if not starts:
        raise ValueError("starts: needs at least one warm start (a configuration per task)")
    scorers = [Scorer(vehicle, t, settings) for t in tasks]
    rows0 = []
    for k, start in enumerate(starts):
        if len(start) != len(tasks):
            raise ValueError(f"starts[{k}]: needs one configuration per task ({len(tasks)}), "
                             f"got {len(start)}")
        x = [c.to_vector() for c in start]
        if any(not np.array_equal(r[:a], x[0][:a]) for r in x):
            raise ValueError(f"starts[{k}]: the tasks' configurations must share their angles")
        rows0.append(x)
    space = _JointSpace(vehicle.search, np.r_[rows0[0][0][:a], np.concatenate(
        [r[a:] for r in rows0[0]])], n, len(tasks))
    seeds = space.reduce(np.array([space.joint(x) for x in rows0]))[:settings.population]
    rng = np.random.default_rng(settings.seed)
    rest = settings.population - len(seeds)
    if rest <= 0:
        z0 = seeds
    elif spread is None:
        z0 = np.vstack([seeds, ga.latin_hypercube(space, rest, rng)])
    else:
        lo, hi = space.lower[space.free], space.upper[space.free]
        around = seeds[np.arange(rest) % len(seeds)]
        z0 = np.vstack([seeds, np.clip(around + rng.normal(0.0, spread, around.shape)
                                       * (hi - lo), lo, hi)])
    problem = ga.problem(int(space.free.sum()), space)
    algorithm = ga.algorithm(settings, problem, z0, settings.seed, settings.generations)

    def total(x, ensembles=None):
        parts = space.per_task(x)
        if ensembles is None:
            return np.sum([s.objectives(p)[2] for s, p in zip(scorers, parts, strict=True)],
                          axis=0)
        return np.sum([[e.objective for e in s.ensemble_fitness(p, ens)]
                       for s, p, ens in zip(scorers, parts, ensembles, strict=True)], axis=0)

    wide = validating(settings, vehicle)
    # Scenario augmentation as in optimizer.optimize: at ``augment_at`` the corners on which
    # the best so far does worst join each task's plants, and the search goes on from its
    # population; the earlier phase's elite is judged with the later one's at the end.
    augment_at = (int(round(settings.generations * settings.augment_at))
                  if wide and settings.adversarial > 0 else -1)
    archive_z, archive_f, history, earlier = [], [], [], []
    best_z, best_f = None, np.inf
    for generation in range(settings.generations):
        if generation == augment_at and best_z is not None:
            for sc, p in zip(scorers, space.per_task(space.full(best_z[None])),
                             strict=True):
                worst = worst_corners(sc, p, vehicle, settings.adversarial)
                sc.ensemble = Ensemble.of((*sc.ensemble.members, *worst), sc.ensemble.noise)
            algorithm = ga.algorithm(settings, problem, algorithm.pop.get("X"), settings.seed + 1,
                                   settings.generations - generation)
            earlier = list(ga.elite(np.vstack(archive_z), np.concatenate(archive_f),
                                  settings.elite))
            archive_z, archive_f, best_z, best_f = [], [], None, np.inf
        pop = algorithm.ask()
        z = pop.get("X")
        f = total(space.full(z))
        Evaluator().eval(StaticProblem(problem, F=f[:, None]), pop)
        algorithm.tell(infills=pop)
        archive_z.append(z)
        archive_f.append(f)
        i = int(np.argmin(f))
        if f[i] < best_f:
            best_z, best_f = z[i].copy(), float(f[i])
        history.append(best_f)
        if progress is not None:
            progress(generation + 1, settings.generations, 0, None)
    all_z, all_f = np.vstack(archive_z), np.concatenate(archive_f)
    k = settings.elite if wide else 1
    picked = [space.full(seeds), space.full(ga.elite(all_z, all_f, k))]
    if earlier:
        picked.append(space.full(np.array(earlier)))
    rows = np.vstack(picked)
    if wide:
        cs = corners(vehicle.uncertainty, n)
        score = total(rows, [Ensemble.of((*s.ensemble.members, *cs), s.ensemble.noise)
                             for s in scorers])
    else:
        score = total(rows)
    best = rows[int(np.argmin(score))]
    configs = tuple(PropulsionConfig.from_vector(p[0], n, name=f"{t.name}_joint")
                    for p, t in zip(space.per_task(best[None]), tasks, strict=True))
    return JointResult(configs=configs, history=history,
                       evaluations=sum(s.evaluations for s in scorers),
                       generations_done=settings.generations,
                       wall_time=time.perf_counter() - t0)


def test_set(vehicle: Vehicle, draws: int = 32, seed: int = TEST_SEED) -> Ensemble:
    """Unseen plants: every corner of the block and ``draws`` uniform draws with noise."""
    random = Ensemble.draw(vehicle, draws, seed=seed, sampling="uniform")
    return Ensemble.of((*corners(vehicle.uncertainty, vehicle.thrusters.n), *random.members),
                       vehicle.uncertainty.sensor_noise)


def selection_plants(vehicle: Vehicle, settings: OptimizerSettings) -> Ensemble:
    """The plants a search's restarts are compared on: K draws plus every corner.

    Drawn from ``SELECT_SEED``, which no search uses, and never the test set.
    """
    draws = Ensemble.draw(vehicle, settings.ensemble, SELECT_SEED, settings.sampling)
    return Ensemble.of((*draws.members, *corners(vehicle.uncertainty, vehicle.thrusters.n)),
                       vehicle.uncertainty.sensor_noise)


def stress_set(vehicle: Vehicle, draws: int = 192, seed: int = STRESS_SEED) -> Ensemble | None:
    """Plants beyond the design block: ``draws`` uniform draws inside the vehicle's ``stress:``.

    Every factor uniform in its range independently per DOF and thruster, each
    current-error axis uniform within ± its bound, the thrust-lag and servo-rate
    factors log-uniform in their ranges, sensor noise at the stress block's σ.
    From their own seed, which no search uses; None when the vehicle has no
    stress block.
    """
    stress = vehicle.stress
    if stress is None:
        return None
    n = vehicle.thrusters.n
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x57E55]))
    members = []
    for _ in range(draws):
        p = draw(stress.block, n, rng, "uniform")
        tc, sr = (float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
                  for lo, hi in (stress.time_constant, stress.servo_rate))
        members.append(dataclasses.replace(p, time_constant=tc, servo_rate=sr))
    return Ensemble.of(members, stress.block.sensor_noise)


@dataclass(frozen=True)
class Sweep:
    """One uncertainty axis at a time pushed beyond the design block (``sweep``).

    ``exact`` holds every plant of every axis but the servo rate and the sensor
    noise (exact sensors), ``servo`` those of the servo-rate axis (flown with the
    slew: without it the servo rate does not act), ``noisy`` one ensemble per
    level of the noise axis; ``index`` maps (axis, level) to (ensemble key,
    member indices): "exact", "servo" or the noise level. ``values`` maps
    (axis, level) to a short text of how far out that is.
    """

    exact: Ensemble
    servo: Ensemble
    noisy: dict[float, Ensemble]  # noise level -> its ensemble
    index: dict[tuple[str, float], tuple[str | float, list[int]]]
    values: dict[tuple[str, float], str]
    levels: tuple[float, ...]


def sweep(vehicle: Vehicle, levels: Sequence[float] = SWEEP_LEVELS) -> Sweep | None:
    """One axis at a time (``SWEEP_AXES``), at ``levels`` × the stress block's extent on it.

    A parameter group at level λ: every DOF (or thruster) at 1 ± λ h (two plants);
    the current error: the corners and the axis points of ± λ × its bound; the
    sensor noise: λ × its σ (``SWEEP_NOISE_SEEDS`` noise seeds); the thrust lag and
    the servo rate: their range's ends raised to λ (factors lo^λ and hi^λ). The
    other axes stay nominal. None when the vehicle has no stress block.
    """
    stress = vehicle.stress
    if stress is None:
        return None
    n = vehicle.thrusters.n
    b = stress.block
    exact: list[Perturbation] = []
    servo: list[Perturbation] = []
    index: dict[tuple[str, float], tuple[str | float, list[int]]] = {}
    values: dict[tuple[str, float], str] = {}
    noisy: dict[float, Ensemble] = {}

    def add(key, plants):
        name, where = ("servo", servo) if key[0] == "servo_rate" else ("exact", exact)
        index[key] = (name, list(range(len(where), len(where) + len(plants))))
        where.extend(plants)

    for lam in levels:
        for g in SWEEP_AXES[:5]:
            h = getattr(b, g)
            kw = "thrust" if g == "thrust_coefficient" else g
            add((g, lam), [Perturbation.from_factors(n, **{kw: 1.0 + sign * lam * h})
                           for sign in (-1.0, 1.0)] if h > 0 else [])
            values[(g, lam)] = f"±{100 * lam * h:.0f} %"
        bound = lam * np.asarray(b.current_error, dtype=float)
        axes = [i for i in range(3) if bound[i] > 0]
        errs = []
        for signs in itertools.product((-1.0, 1.0), repeat=len(axes)):
            e = np.zeros(3)
            e[axes] = np.array(signs) * bound[axes]
            errs.append(e)
        for i in axes:
            for sign in (-1.0, 1.0):
                e = np.zeros(3)
                e[i] = sign * bound[i]
                errs.append(e)
        add(("current_error", lam), [Perturbation.from_factors(n, current_error=e)
                                     for e in errs] if axes else [])
        values[("current_error", lam)] = f"±{lam * max(b.current_error):.3g} m/s"
        sn = b.sensor_noise
        noise = SensorNoise(sn.position * lam, sn.attitude * lam, sn.velocity * lam,
                            sn.angular_rate * lam)
        noisy[lam] = Ensemble.of([dataclasses.replace(Perturbation.nominal(n), noise_seed=k)
                                  for k in range(SWEEP_NOISE_SEEDS)], noise)
        index[("sensor_noise", lam)] = (lam, list(range(SWEEP_NOISE_SEEDS)))
        values[("sensor_noise", lam)] = (f"σ {100 * noise.position:.2g} cm, "
                                         f"{math.degrees(noise.attitude):.2g}°")
        for name, (lo, hi), key in (("time_constant", stress.time_constant,
                                     "thrust_time_constant"),
                                    ("servo_rate", stress.servo_rate, "servo_rate")):
            factors = sorted({lo ** lam, hi ** lam} - {1.0})
            add((key, lam), [Perturbation.from_factors(n, **{name: f}) for f in factors])
            values[(key, lam)] = " / ".join(f"×{f:.2g}" for f in factors) or "×1"
    return Sweep(exact=Ensemble.of(exact), servo=Ensemble.of(servo), noisy=noisy, index=index,
                 values=values, levels=tuple(levels))


def _rollout_figures(s, x, ensemble, angles0, health=None):
    """(rms, rms_bow, energy, J, lost) per plant of ``ensemble`` for genome row ``x``."""
    r = s.rollout.run(x, ensemble=ensemble, health=health, angles0=angles0)
    _, _, total, lost, energy = lane_objectives(r, s.rollout.steps, s.settings)
    return r.rms, r.rms_bow, energy, total, lost


def slew_time(vehicle: Vehicle, angles0: ArrayLike, angles: ArrayLike, dt: float,
              rate: float = 1.0, tolerance: float = SLEW_TOLERANCE) -> float:
    """Time (s) the servos take to bring every angle within ``tolerance`` rad of ``angles``.

    From ``angles0`` (2N,) rad, the servo law of the rollout (``kernels.servo_step``)
    at ``rate`` × the rated servo speed, steps of ``dt`` s.
    """
    t = vehicle.thrusters
    a = np.array(angles0, dtype=float)
    target = np.ascontiguousarray(angles, dtype=float)
    gain = 1.0 - math.exp(-dt / t.servo_time_constant)
    limit = t.max_rate * rate * dt
    steps = 0
    while np.max(np.abs(target - a)) > tolerance:
        kernels.servo_step(a, target, gain, limit, a.size)
        steps += 1
    return steps * dt


def score_design(vehicle: Vehicle, task: Task, config: PropulsionConfig,
                 settings: OptimizerSettings, tests: Ensemble, stress: Ensemble | None = None,
                 angles0: ArrayLike | None = None, health: ThrusterHealth | None = None
                 ) -> dict[str, Any]:
    """A design's figures on ``task``: nominal, over the plants of ``tests`` and of ``stress``.

    Returns a JSON-ready dict: nominal RMS (tracking point and bow), energy and
    objective; the test set's mean and worst RMS, worst bow RMS, mean energy,
    mean objective and the number of plants on which control was lost. With a
    ``stress`` ensemble (``stress_set``) also its mean, 95th-percentile and worst
    RMS, worst bow RMS, mean energy, mean objective and lost plants, as the mission
    flies the task (the servos have arrived: angles held from t = 0). With
    ``angles0`` (2N,) rad, the thruster angles the task is reached with (the
    previous task's), when they differ from the design's: the same figures flown
    without waiting (``nowait_*``: the servos slewing from ``angles0`` at each
    plant's rate as the task starts) and the slew's duration at the rated servo
    speed and at the stress block's slowest (``slew_time_rated``, ``slew_time_slowest``,
    s), and its largest angle change (``slew_deg``). ``health``: the thrusters'
    (known and true) health, e.g. a contingency's dead thruster.
    """
    s = Scorer(vehicle, task, dataclasses.replace(settings, ensemble=1), health=health)
    x = config.to_vector()[None]
    nom = s.fitness(x)[0]
    rms, bow, energy, total, lost = _rollout_figures(s, x, tests, None, health)
    row: dict[str, Any] = {"nominal_rms": nom.rms, "nominal_rms_bow": nom.rms_bow,
                           "nominal_energy": nom.energy, "objective": nom.objective,
                           "nominal_lost": nom.lost,
                           "test_mean_rms": float(rms.mean()), "test_worst_rms": float(rms.max()),
                           "test_worst_rms_bow": float(bow.max()),
                           "test_mean_energy": float(energy.mean()),
                           "test_mean_objective": float(np.mean(total)),
                           "test_plants": int(rms.size),
                           "lost": int(lost.sum()), "lost_control": bool(lost.any())}
    if stress is None:
        return row
    rms, bow, energy, total, lost = _rollout_figures(s, x, stress, None, health)
    row.update(stress_mean_rms=float(rms.mean()),
               stress_p95_rms=float(np.percentile(rms, STRESS_PERCENTILE)),
               stress_worst_rms=float(rms.max()), stress_worst_rms_bow=float(bow.max()),
               stress_mean_energy=float(energy.mean()),
               stress_mean_objective=float(np.mean(total)),
               stress_plants=int(rms.size), stress_lost=int(lost.sum()),
               stress_lost_plants=[int(i) for i in np.flatnonzero(lost)])
    own = x[0, :2 * vehicle.thrusters.n]
    row["slews"] = angles0 is not None and bool(np.any(np.asarray(angles0) != own))
    if row["slews"]:
        assert angles0 is not None  # "slews" says it is
        rms, _, _, _, lost = _rollout_figures(s, x, stress, angles0, health)
        slowest = vehicle.stress.servo_rate[0] if vehicle.stress is not None else 1.0
        row.update(nowait_mean_rms=float(rms.mean()),
                   nowait_p95_rms=float(np.percentile(rms, STRESS_PERCENTILE)),
                   nowait_worst_rms=float(rms.max()), nowait_lost=int(lost.sum()),
                   slew_deg=float(np.degrees(np.max(np.abs(own - np.asarray(angles0))))),
                   slew_time_rated=slew_time(vehicle, angles0, own, task.dt),
                   slew_time_slowest=slew_time(vehicle, angles0, own, task.dt, slowest))
    return row


def plant_objectives(vehicle: Vehicle, task: Task, config: PropulsionConfig,
                     settings: OptimizerSettings, ensemble: Ensemble,
                     angles0: ArrayLike | None = None) -> np.ndarray:
    """The objective J of ``config`` on each plant of ``ensemble`` (K,), as a search scores it."""
    s = Scorer(vehicle, task, dataclasses.replace(settings, ensemble=1))
    return _rollout_figures(s, config.to_vector()[None], ensemble, angles0)[3]


def score_sweep(vehicle: Vehicle, task: Task, config: PropulsionConfig,
                settings: OptimizerSettings, plan: Sweep, angles0: ArrayLike | None = None
                ) -> dict[str, dict[str, dict[str, int | float]]]:
    """A design's figures on every (axis, level) of a ``sweep`` plan on ``task``.

    Returns ``{axis: {level: {"lost": plants lost, "plants": count, "worst_rms": m}}}``
    (levels as text keys). The servo-rate axis is flown without waiting for the
    servos, from ``angles0`` (as ``score_design``'s ``nowait_*``: where the servo rate
    acts; nothing is lost there without a slew), the other axes as the mission
    flies them.
    """
    s = Scorer(vehicle, task, dataclasses.replace(settings, ensemble=1))
    x = config.to_vector()[None]
    runs: dict[str | float, tuple[np.ndarray, ...]] = {
        "exact": _rollout_figures(s, x, plan.exact, None)}
    if plan.servo.size:
        runs["servo"] = _rollout_figures(s, x, plan.servo, angles0)
    for lam, ens in plan.noisy.items():
        runs[lam] = _rollout_figures(s, x, ens, None)
    out: dict[str, dict[str, dict[str, int | float]]] = {}
    for (axis, lam), (key, members) in plan.index.items():
        rms, _, _, _, lost = runs[key]
        out.setdefault(axis, {})[f"{lam:g}"] = {
            "lost": int(lost[members].sum()), "plants": len(members),
            "worst_rms": float(rms[members].max()) if members else 0.0}
    return out


def config_summary(config: PropulsionConfig) -> dict[str, list[float]]:
    """Angles (deg), gains and tracking point of a configuration, rounded, for a report."""
    return {"azimuth_deg": np.round(np.degrees(config.azimuth), 1).tolist(),
            "elevation_deg": np.round(np.degrees(config.elevation), 1).tolist(),
            "kp": np.round(config.kp, 3).tolist(), "kd": np.round(config.kd, 3).tolist(),
            "ki": np.round(config.ki, 3).tolist(),
            "tracking_point": np.round(config.tracking_point, 3).tolist()}


__all__ = ["JointResult", "Population", "Sweep", "config_summary", "gains_only", "held",
           "optimize_joint", "optimize_static", "plant_objectives", "score_design",
           "score_sweep", "selection_plants", "slew_time", "stress_set", "sweep", "test_set"]
