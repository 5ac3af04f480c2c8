"""Designs to compare the per-task reconfiguration with, and their evaluation on unseen plants.

* ``gains_only``: a configuration's thruster angles held, its gains, integral
  gains and tracking point optimised (the fixed design with the best control
  the same method can find);
* ``optimize_static``: one configuration for the whole mission, the GA
  minimising the sum of the tasks' objectives (the best single static design,
  found with the same method and the same total budget as per-task
  reconfiguration: each candidate costs one rollout per task, so population ×
  generations candidates = the per-task runs' evaluations);
* ``test_set`` / ``score_design``: every corner of the vehicle's uncertainty
  block plus uniform random draws (with sensor noise) from a seed no search
  used, and a design's nominal and test-set figures on each task.
"""

import dataclasses
import time

import numpy as np
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population
from pymoo.problems.static import StaticProblem

from .configuration import PropulsionConfig, SearchBounds
from .optimizer import (
    OptimizationResult,
    Scorer,
    _algorithm,
    _elite,
    _problem,
    _Space,
    latin_hypercube,
    optimize,
    validating,
)
from .uncertainty import Ensemble, corners

TEST_SEED = 424242  # the held-out draws' seed: no search uses it
SELECT_SEED = 515151  # the plants restarts are compared on (with the corners)


def held(vehicle, config, genes="angles"):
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


def gains_only(vehicle, task, config, settings, **kwargs):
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


def optimize_static(vehicle, tasks, current, settings, progress=None):
    """One configuration for all ``tasks``: the GA on the sum of their objectives.

    The same operators, ensemble and validation as ``optimizer.optimize`` (no
    scenario augmentation: the corners enter through the final validation).
    Returns an OptimizationResult whose fitness fields are those of the first
    task (use ``score_design`` for per-task figures).
    """
    t0 = time.perf_counter()
    n = vehicle.thrusters.n
    scorer = _MissionScorer(vehicle, tasks, settings)
    space = _Space(vehicle.search, current.to_vector(), n)
    dim = int(space.free.sum())
    rng = np.random.default_rng(settings.seed)
    z0 = np.vstack([space.reduce(space.template[None]),
                    latin_hypercube(space, settings.population - 1, rng)])
    problem = _problem(dim, space)
    algorithm = _algorithm(settings, problem, z0, settings.seed, settings.generations)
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
    rows = np.vstack([space.template[None], space.full(_elite(all_z, all_f, k))])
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


def test_set(vehicle, draws=32, seed=TEST_SEED):
    """Unseen plants: every corner of the block and ``draws`` uniform draws with noise."""
    random = Ensemble.draw(vehicle, draws, seed=seed, sampling="uniform")
    return Ensemble.of((*corners(vehicle.uncertainty, vehicle.thrusters.n), *random.members),
                       vehicle.uncertainty.sensor_noise)


def selection_plants(vehicle, settings):
    """The plants a search's restarts are compared on: K draws plus every corner.

    Drawn from ``SELECT_SEED``, which no search uses, and never the test set.
    """
    draws = Ensemble.draw(vehicle, settings.ensemble, SELECT_SEED, settings.sampling)
    return Ensemble.of((*draws.members, *corners(vehicle.uncertainty, vehicle.thrusters.n)),
                       vehicle.uncertainty.sensor_noise)


def score_design(vehicle, task, config, settings, tests, health=None):
    """A design's figures on ``task``: nominal, and over the plants of ``tests``.

    Returns a JSON-ready dict: nominal RMS (tracking point and bow), energy and
    objective; the test set's mean and worst RMS, worst bow RMS, mean energy and
    the number of plants on which control was lost. ``health``: the thrusters'
    (known and true) health, e.g. a contingency's dead thruster.
    """
    s = Scorer(vehicle, task, dataclasses.replace(settings, ensemble=1), health=health)
    x = config.to_vector()[None]
    nom = s.fitness(x)[0]
    r = s.rollout.run(x, ensemble=tests, health=health)
    from .optimizer import lane_objectives

    _, _, _, lost, energy = lane_objectives(r, s.rollout.steps, s.settings)
    return {"nominal_rms": nom.rms, "nominal_rms_bow": nom.rms_bow,
            "nominal_energy": nom.energy, "objective": nom.objective,
            "test_mean_rms": float(r.rms.mean()), "test_worst_rms": float(r.rms.max()),
            "test_worst_rms_bow": float(r.rms_bow.max()),
            "test_mean_energy": float(energy.mean()), "test_plants": int(r.rms.size),
            "lost": int(lost.sum()), "lost_control": bool(lost.any())}


def config_summary(config):
    """Angles (deg), gains and tracking point of a configuration, rounded, for a report."""
    return {"azimuth_deg": np.round(np.degrees(config.azimuth), 1).tolist(),
            "elevation_deg": np.round(np.degrees(config.elevation), 1).tolist(),
            "kp": np.round(config.kp, 3).tolist(), "kd": np.round(config.kd, 3).tolist(),
            "ki": np.round(config.ki, 3).tolist(),
            "tracking_point": np.round(config.tracking_point, 3).tolist()}


__all__ = ["Population", "config_summary", "gains_only", "held", "optimize_static",
           "score_design", "selection_plants", "test_set"]
