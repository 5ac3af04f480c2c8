"""Live refinement: search at the study's rate, check at the flying rate, never worse.

In flight the optimizer refines what the plan (``core.plan``) holds: its
configuration for a task is the search's seed and its baseline. ``refine``
runs ``optimizer.optimize`` on the task sampled at ``search_rate_hz`` (the
study's 20 Hz: the rollouts cost 2.5 times less than at a 50 Hz control rate,
and rank a population alike — ``make bench`` prints Spearman's ρ), then scores
the baseline and the search's answer *at the flying rate* on the same plants:
the request's ensemble, and every corner of the uncertainty block when the
search validates on them. The refinement is answered only when it scores
lower there; otherwise the answer is the baseline itself. Both objectives go
back to the caller, who keeps the plan unless the refinement wins.
"""

import dataclasses
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .cache import ResultCache
from .configuration import PropulsionConfig
from .designs import held
from .faults import ThrusterHealth
from .objective import EnsembleFitness, Fitness
from .optimizer import OptimizationResult, optimize
from .policy import Answer
from .scoring import Scorer, validating
from .settings import OptimizerSettings
from .tasks import Task
from .uncertainty import Ensemble, corners
from .vehicle import Vehicle

# Lane-steps per second the flying-rate check is budgeted at (well below what two loaded
# cores do), so the search leaves it its time inside the deadline.
CHECK_RATE = 2.0e6
CHECK_SHARE_MAX = 0.4  # of the deadline, at most


@dataclass
class Refinement:
    """What ``refine`` found: the answer, and both objectives on the same plants."""

    config: PropulsionConfig  # the refinement, or the baseline when it did not win
    improved: bool
    baseline_score: float  # objective at the flying rate on the check plants
    refined_score: float
    baseline_ensemble: EnsembleFitness  # at the flying rate, check plants
    refined_ensemble: EnsembleFitness
    baseline_fitness: Fitness  # nominal plant, flying rate
    refined_fitness: Fitness
    search: OptimizationResult  # at the search rate
    check_plants: int
    wall_time: float  # s, search and check


def at_rate(task: Task, rate_hz: float) -> Task:
    """``task`` sampled at ``rate_hz`` (0: as it is)."""
    return task if not rate_hz else dataclasses.replace(task, dt=1.0 / float(rate_hz))


def check_plants(vehicle: Vehicle, settings: OptimizerSettings) -> Ensemble:
    """The plants both configurations are scored on at the flying rate."""
    ens = Ensemble.draw(vehicle, settings.ensemble, settings.seed, settings.sampling)
    if validating(settings, vehicle):
        return Ensemble.of((*ens.members, *corners(vehicle.uncertainty, vehicle.thrusters.n)),
                           ens.noise)
    return ens


def refine(vehicle: Vehicle, task: Task, baseline: PropulsionConfig,
           settings: OptimizerSettings | None = None, search_rate_hz: float = 0.0,
           health: ThrusterHealth | None = None, x0: np.ndarray | None = None,
           progress: Callable[[int, int, int, Fitness], object] | None = None,
           cancel: threading.Event | None = None, cache: ResultCache | None = None,
           hold_tracking_point: bool = False) -> Refinement:
    """Refine ``baseline`` for ``task`` (at its flying rate ``task.dt``); a Refinement.

    The search flies the task at ``search_rate_hz`` (0: at its own rate) and
    leaves part of ``settings.deadline`` to the check at the flying rate. With
    ``hold_tracking_point`` it keeps the baseline's tracking point (the task
    change then moves the vehicle no further than the plan's would).
    """
    settings = settings or OptimizerSettings()
    t0 = time.perf_counter()
    plants = check_plants(vehicle, settings)
    flying = Scorer(vehicle, task, settings, ensemble=plants, health=health, x0=x0)
    check_s = 2 * plants.size * flying.rollout.steps / CHECK_RATE
    search_settings = settings
    if settings.deadline > 0:
        left = settings.deadline - min(check_s, CHECK_SHARE_MAX * settings.deadline)
        search_settings = dataclasses.replace(settings, deadline=max(left, 1e-3))
    search_task = at_rate(task, search_rate_hz)
    searched = held(vehicle, baseline, "tracking_point") if hold_tracking_point else vehicle
    result = optimize(searched, search_task, baseline, search_settings, progress=progress,
                      cancel=cancel, cache=cache, health=health, x0=x0)
    rows = np.vstack([baseline.to_vector(), result.best.to_vector()])
    same = bool(np.array_equal(rows[0], rows[1]))
    ens = flying.ensemble_fitness(rows[:1] if same else rows)
    nom = flying.fitness(rows[:1] if same else rows)
    b_ens, b_fit = ens[0], nom[0]
    r_ens, r_fit = (ens[0], nom[0]) if same else (ens[1], nom[1])
    improved = (not same) and r_ens.objective < b_ens.objective and not r_fit.diverged
    config = result.best if improved else baseline
    return Refinement(config=config, improved=improved, baseline_score=b_ens.objective,
                      refined_score=r_ens.objective, baseline_ensemble=b_ens,
                      refined_ensemble=r_ens, baseline_fitness=b_fit, refined_fitness=r_fit,
                      search=result, check_plants=plants.size,
                      wall_time=time.perf_counter() - t0)


def answer_of(ref: Refinement) -> Answer:
    """The policy's Answer of a Refinement."""
    s = ref.search
    return Answer(success=True, config=ref.config, message=(
        f'objective {ref.baseline_score:.4g} -> {ref.refined_score:.4g} on {ref.check_plants} '
        f'plants at the flying rate, {s.generations_done} generations, '
        f'{ref.wall_time:.2f} s ({s.stopped_by})'),
        baseline_score=ref.baseline_score,
        refined_score=ref.refined_score,
        info={'generations': s.generations_done, 'evaluations': s.evaluations,
              'wall_time': ref.wall_time, 'stopped_by': s.stopped_by,
              'improved': ref.improved, 'check_plants': ref.check_plants,
              'baseline_worst_rms': ref.baseline_ensemble.worst_rms,
              'refined_worst_rms': ref.refined_ensemble.worst_rms,
              'baseline_lost': ref.baseline_ensemble.lost,
              'refined_lost': ref.refined_ensemble.lost})

