"""Genetic optimisation of the propulsive configuration for one task (seed paper, Section 4).

Genome: every thruster's (azimuth, elevation), the computed-torque gains K_p, K_d
per DOF, the integral gains (as K_i / (K_p K_d)) and the tracking point r_p;
bounds from the vehicle file. Genes whose range is a single value (a fixed
mount), and the angles of a thruster known to be stuck or dead, are held, not
searched.

Scoring (lower is better). Every candidate is simulated over the whole task by
the batched rollout on each of the K truth plants of an ensemble
(``uncertainty.Ensemble``: the same K plants for every candidate of a request,
drawn from its seed; K = 1 is the nominal model alone), starting on the
reference; its objective J is the ensemble aggregate of the lanes' objectives
(``objective``: tracking and energy, normalised, with penalties), scored in
chunks by ``scoring.Scorer``.

Algorithms: a real-coded GA (pymoo: tournament selection, SBX crossover,
polynomial mutation, elitist survival) on J, or NSGA-II on the aggregated
(f_track, f_energy) with the weighted choice taken from the final front. The
whole population goes through batched rollouts, in chunks; a deadline or a
cancel is honoured inside a batch too: an alarm thread sets a flag the rollout
kernels look at every ``kernels.STOP_EVERY`` control steps, the lanes it stops
do not count, and the search answers with the best it has scored (at the
latest, the configuration in use). The first generation is scored before the
GA is set up, so a large population costs pymoo's set-up only when there is
time for a second one. The search is anytime, warm-started from the current
configuration and from cached results for the same problem, and deterministic
when it runs to its generations: one seed gives one result whatever the number
of threads, since every lane is independent.
"""

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from pymoo.core.evaluator import Evaluator
from pymoo.problems.static import StaticProblem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from . import ga
from .cache import ResultCache
from .configuration import PropulsionConfig
from .faults import ThrusterHealth
from .objective import RMS_SCALE, TRUNCATE_FACTOR, EnsembleFitness, Fitness, lane_objectives
from .scoring import Alarm, Scorer, evaluate, evaluate_ensemble, validating, worst_corners
from .settings import ALGORITHMS, LOST_RMS, OptimizerSettings
from .tasks import Task
from .uncertainty import Ensemble, corners
from .vehicle import Vehicle

# The names a user of the optimiser reaches for, from their homes (objective, scoring,
# cache, settings): ``from auv_reconfig.core.optimizer import optimize, evaluate, ...``.
__all__ = ["ALGORITHMS", "LOST_RMS", "Alarm", "EnsembleFitness", "Fitness",
           "OptimizationResult", "OptimizerSettings", "ResultCache", "Scorer", "evaluate",
           "evaluate_ensemble", "lane_objectives", "optimize", "validating"]

# Share of a deadline the search leaves to the elite's validation on the corners.
VALIDATION_SHARE = 0.25


@dataclass
class OptimizationResult:
    """What an optimisation found; ``history`` has the best J after each generation.

    ``best_fitness`` / ``current_fitness`` are on the nominal plant,
    ``best_ensemble`` / ``current_ensemble`` over the request's ensemble.
    """

    best: PropulsionConfig
    best_fitness: Fitness
    current_fitness: Fitness
    generations_done: int
    evaluations: int
    wall_time: float  # s
    cached: bool = False
    history: list[float] = field(default_factory=list)
    pareto: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (f_track, f_energy)
    pareto_rms_energy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    stopped_by: str = "generations"  # or "deadline", "cancel", "cache"
    best_ensemble: EnsembleFitness | None = None
    current_ensemble: EnsembleFitness | None = None


def optimize(vehicle: Vehicle, task: Task, current: PropulsionConfig,
             settings: OptimizerSettings | None = None,
             progress: Callable[[int, int, int, Fitness], object] | None = None,
             cancel: threading.Event | None = None, cache: ResultCache | None = None,
             health: ThrusterHealth | None = None, x0: ArrayLike | None = None,
             kernel: str = "auto") -> OptimizationResult:
    """Search the best configuration for ``task`` starting from ``current``.

    Parameters
    ----------
    vehicle, task : core Vehicle and Task
    current : PropulsionConfig
        Configuration in use: warm start and baseline of the answer.
    settings : OptimizerSettings
    progress : callable(generation, generations, evaluations, best: Fitness), optional
        Called after every generation.
    cancel : threading.Event, optional
        When set, the search stops within one evaluation chunk and returns the best so far.
    cache : ResultCache, optional
    health : faults.ThrusterHealth, optional
        Known thruster health: stuck and dead thrusters' angles are held, and every
        candidate is flown with it (default: all healthy).
    x0 : array_like (12,), optional
        Initial state of every candidate (default: its tracking point on the reference).

    Returns
    -------
    OptimizationResult
    """
    settings = settings or OptimizerSettings()
    t0 = time.perf_counter()
    deadline = t0 + settings.deadline if settings.deadline > 0 else None
    n = vehicle.thrusters.n
    # The elite's validation on the corners must fit in the deadline too: the search
    # leaves it a share of the time (it takes what the search leaves over anyway).
    search_deadline = deadline
    if deadline is not None and validating(settings, vehicle):
        search_deadline = t0 + (1.0 - VALIDATION_SHARE) * settings.deadline
    health = health if health is not None and health.any_fault else None
    space = ga.SearchSpace(vehicle.search, current.to_vector(), n, health)
    start = space.template.copy()
    scorer = Scorer(vehicle, task, settings, health=health, x0=x0, kernel=kernel)
    problem_key = run_key = None
    if cache is not None:
        problem_key = ResultCache.problem_key(vehicle, task, health, x0)
        run_key = ResultCache.run_key(problem_key, settings, start)
        hit = cache.get(run_key)
        if hit is not None:
            best_x = np.array(hit["genome"])
            best_fit, current_fit = scorer.fitness(np.vstack([best_x, start]))
            best_ens, current_ens = scorer.ensemble_fitness(np.vstack([best_x, start]))
            best = PropulsionConfig.from_vector(best_x, n, name=f"optimised_{task.name}")
            return OptimizationResult(
                best=best, best_fitness=best_fit, current_fitness=current_fit,
                generations_done=hit["generations"], evaluations=hit["evaluations"],
                wall_time=time.perf_counter() - t0, cached=True, stopped_by="cache",
                best_ensemble=best_ens, current_ensemble=current_ens)
    # The answer is never worse than the configuration in use: its figures first, inside
    # the deadline, so that after the search only a better one has to be flown again.
    (current_fit,), (current_ens,) = scorer.fitness(start[None]), scorer.ensemble_fitness(
        start[None])
    search_members = scorer.ensemble
    dim = int(space.free.sum())
    seeds = [start] + (cache.warm_starts(problem_key)
                       if cache is not None and problem_key is not None else [])
    z_seed = space.reduce(np.array(seeds))[: settings.population]
    rng = np.random.default_rng(settings.seed)
    z_lhs = (ga.latin_hypercube(space, settings.population - len(z_seed), rng)
             if settings.population > len(z_seed) else None)
    z0 = z_seed if z_lhs is None else np.vstack([z_seed, z_lhs])
    problem = ga.problem(dim, space, n_obj=2 if settings.algorithm == "nsga2" else 1)
    algorithm = None  # set up once the first generation (z0) is scored
    # Scenario augmentation: halfway, the worst corners of the block for the best so far
    # join the ensemble and the search goes on from its population on the wider set.
    augment_at = (int(round(settings.generations * settings.augment_at))
                  if validating(settings, vehicle) and settings.adversarial > 0 else -1)
    earlier = []  # the elite of the phase before the augmentation (judged again at the end)

    archive_z, archive_f = [], []
    history = []
    stopped_by = "generations"
    best_so_far = None
    best_z = None
    gen_times = []
    generation = 0
    ise_limit = np.inf
    with Alarm(search_deadline, cancel, reserve=scorer.tail) as alarm:
        while generation < settings.generations:
            if generation == augment_at and best_z is not None:
                assert algorithm is not None  # set up in the generation that set best_z
                worst = worst_corners(scorer, space.full(best_z[None]), vehicle,
                                       settings.adversarial)
                scorer.ensemble = Ensemble.of((*scorer.ensemble.members, *worst),
                                              scorer.ensemble.noise)
                # The objective changed: earlier scores are on the smaller set; start again
                # from the current population, and judge the answer on this phase alone.
                algorithm = ga.algorithm(settings, problem, algorithm.pop.get("X"),
                                       settings.seed + 1, settings.generations - generation)
                earlier = list(ga.elite(np.vstack(archive_z), np.vstack(archive_f)[:, 2],
                                      settings.elite))
                archive_z, archive_f = [], []
                best_so_far, best_z, ise_limit = None, None, np.inf
            tg = time.perf_counter()
            if algorithm is None:
                z = z0  # the first generation, scored before pymoo is set up (module docstring)
            else:
                pop = algorithm.ask()
                z = pop.get("X")
            f_track, f_energy, total, r, done = scorer.objectives(space.full(z), ise_limit, alarm)
            if len(done) < len(z):
                # Interrupted inside the generation: keep what was scored, tell pymoo nothing.
                if len(done):
                    assert r is not None  # objectives gives the result of what it scored
                    archive_z.append(z[done])
                    archive_f.append(np.c_[f_track, f_energy, total,
                                           r.grid(r.rms).mean(axis=1),
                                           r.grid(r.energy).mean(axis=1)])
                stopped_by = "cancel" if cancel is not None and cancel.is_set() else "deadline"
                break
            assert r is not None  # every row of z was scored (z is never empty)
            objectives = (np.c_[f_track, f_energy] if settings.algorithm == "nsga2"
                          else total[:, None])
            if algorithm is None:
                algorithm = ga.algorithm(settings, problem, z0, settings.seed,
                                         settings.generations)
                pop = algorithm.ask()
                # pymoo's first population is z0 without exact duplicates: z0's scores, picked.
                first: dict[bytes, int] = {}
                for i, row in enumerate(z0):
                    first.setdefault(row.tobytes(), i)
                objectives = objectives[[first[row.tobytes()] for row in pop.get("X")]]
            Evaluator().eval(StaticProblem(problem, F=objectives), pop)
            algorithm.tell(infills=pop)
            rms = r.grid(r.rms).mean(axis=1)
            archive_z.append(z)
            archive_f.append(np.c_[f_track, f_energy, total, rms, r.grid(r.energy).mean(axis=1)])
            i = int(np.argmin(total))
            if best_so_far is None or total[i] < best_so_far.objective:
                best_z = z[i].copy()
                g = r.grid
                best_so_far = Fitness(ise=float(g(r.ise)[i].mean()), rms=float(rms[i]),
                                      energy=float(g(r.energy)[i].mean()),
                                      saturation=float(g(r.saturation)[i].mean()),
                                      objective=float(total[i]),
                                      diverged=bool(np.any(g(r.diverged)[i])),
                                      f_track=float(f_track[i]), f_energy=float(f_energy[i]))
                if not best_so_far.diverged:
                    worst_rms = float(g(r.rms)[i].max())
                    ise_limit = ((TRUNCATE_FACTOR * max(worst_rms, RMS_SCALE)) ** 2
                                 * scorer.rollout.steps * task.dt)
            generation += 1
            history.append(best_so_far.objective)
            if progress is not None:
                progress(generation, settings.generations, scorer.evaluations, best_so_far)
            gen_times.append(time.perf_counter() - tg)
            if cancel is not None and cancel.is_set():
                stopped_by = "cancel"
                break
            # Anytime: stop when the next generation would overrun the deadline.
            if search_deadline is not None and generation < settings.generations:
                ends = time.perf_counter() + float(np.median(gen_times))
                due = alarm.due()
                assert due is not None  # the alarm was set with search_deadline
                if ends > due:
                    stopped_by = "deadline"
                    break

    picked = [start]
    if archive_z:
        all_z = np.vstack(archive_z)
        all_f = np.vstack(archive_f)
        front = NonDominatedSorting().do(all_f[:, :2], only_non_dominated_front=True)
        order = np.argsort(all_f[front, 0])
        pareto, pareto_re = all_f[front][order, :2], all_f[front][order, 3:5]
        # The weighted choice over everything evaluated lies on that front by construction;
        # with validation the elite goes on to the wider set of plants.
        k = settings.elite if validating(settings, vehicle) else 1
        picked += list(space.full(ga.elite(all_z, all_f[:, 2], k)))
        if earlier:
            picked += list(space.full(np.array(earlier)))
    else:
        pareto, pareto_re = np.zeros((0, 2)), np.zeros((0, 2))
    rows = np.vstack(picked)
    wide = None
    if validating(settings, vehicle) and len(rows) > 2:
        # The elite (best first) on the search's plants plus every corner, in chunks: at
        # the deadline the answer is chosen among the rows judged so far. When not even
        # the configuration in use and the search's best could be judged in time, the
        # choice is made on the search's own plants (below).
        judge = Ensemble.of((*scorer.ensemble.members,
                             *corners(vehicle.uncertainty, vehicle.thrusters.n)),
                            scorer.ensemble.noise)
        with Alarm(deadline, cancel, reserve=scorer.tail) as late:
            wide, judged = scorer.judge(rows, judge, late, first=2)
        if judged >= 2:
            keep = [0, 1 + int(np.argmin(wide[1:judged]))]
            rows, wide = rows[keep], wide[keep]
        else:
            rows, wide = rows[:2], None
    if scorer.ensemble is not search_members:  # augmented: the same plants for both
        (current_ens,) = scorer.ensemble_fitness(start[None])
    best_x, best_ens, best_fit = start.copy(), current_ens, current_fit
    if len(rows) > 1 and (wide is None or wide[1] < wide[0]):
        (ens,) = scorer.ensemble_fitness(rows[1:2])
        if wide is not None or ens.objective < current_ens.objective:
            (nom,) = scorer.fitness(rows[1:2])
            best_x, best_ens, best_fit = rows[1], ens, nom
    # Otherwise the answer is what is flying now: never worse than that.
    best = PropulsionConfig.from_vector(best_x, n, name=f"optimised_{task.name}")
    result = OptimizationResult(
        best=best, best_fitness=best_fit, current_fitness=current_fit,
        generations_done=generation, evaluations=scorer.evaluations,
        wall_time=time.perf_counter() - t0, history=history, pareto=pareto,
        pareto_rms_energy=pareto_re, stopped_by=stopped_by, best_ensemble=best_ens,
        current_ensemble=current_ens)
    if cache is not None and stopped_by == "generations":
        assert run_key is not None and problem_key is not None  # set with the cache
        cache.put(run_key, problem_key, best_x, best_fit, generation, scorer.evaluations,
                  best_ens)
    return result
