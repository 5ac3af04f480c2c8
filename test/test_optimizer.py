"""GA optimiser: determinism, anytime behaviour, caching, warm start, validation.

Runs on a shortened hover task with a small budget so the tier stays fast; the
full-budget figures come from ``make bench`` and ``make results``.
"""

import dataclasses
import threading
from pathlib import Path

import numba
import numpy as np
import pytest
from numpy.testing import assert_allclose

from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import (
    OptimizerSettings,
    ResultCache,
    Scorer,
    evaluate,
    optimize,
)

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def problem():
    mission = load_mission(REPO / "config/missions/tidal_turbine.yaml")
    task = dataclasses.replace(mission.task("hub_hover"), duration=12.0)
    return mission.vehicle, task


def _small(**kw):
    return OptimizerSettings(**{"population": 16, "generations": 6, "seed": 3, **kw})


def test_same_seed_same_result_whatever_the_thread_count(problem):
    vehicle, task = problem
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = optimize(vehicle, task, vehicle.baseline_configuration, _small())
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = optimize(vehicle, task, vehicle.baseline_configuration, _small())
    finally:
        numba.set_num_threads(threads)
    assert_allclose(one.best.to_vector(), many.best.to_vector(), rtol=0, atol=0)
    assert one.best_fitness == many.best_fitness
    assert one.history == many.history


def test_another_seed_searches_differently(problem):
    vehicle, task = problem
    a = optimize(vehicle, task, vehicle.baseline_configuration, _small(seed=1))
    b = optimize(vehicle, task, vehicle.baseline_configuration, _small(seed=2))
    assert not np.array_equal(a.best.to_vector(), b.best.to_vector())


def test_beats_the_fixed_design_and_never_answers_worse(problem):
    vehicle, task = problem
    res = optimize(vehicle, task, vehicle.baseline_configuration, _small())
    assert res.best_fitness.objective < res.current_fitness.objective
    assert res.best_fitness.rms < res.current_fitness.rms
    # History is best-so-far, so it never increases.
    assert all(b <= a for a, b in zip(res.history, res.history[1:], strict=False))
    assert res.evaluations >= 16 * 6
    assert vehicle.search.contains(res.best.to_vector())


def test_fitness_matches_an_independent_evaluation(problem):
    vehicle, task = problem
    res = optimize(vehicle, task, vehicle.baseline_configuration, _small())
    again = evaluate(vehicle, task, [res.best])[0]
    assert again.rms == pytest.approx(res.best_fitness.rms, rel=1e-12)
    assert again.energy == pytest.approx(res.best_fitness.energy, rel=1e-12)


def test_deadline_returns_best_so_far(problem):
    vehicle, task = problem
    res = optimize(vehicle, task, vehicle.baseline_configuration,
                   _small(generations=100000, deadline=1.0))
    assert res.stopped_by == "deadline"
    assert 1 <= res.generations_done < 100000
    assert res.wall_time < 3.0
    assert res.best_fitness.objective <= res.current_fitness.objective


def test_cancel_stops_after_the_running_generation(problem):
    vehicle, task = problem
    cancel = threading.Event()
    seen = []

    def progress(generation, generations, evaluations, best):
        seen.append(generation)
        if generation == 2:
            cancel.set()

    res = optimize(vehicle, task, vehicle.baseline_configuration, _small(generations=50),
                   progress=progress, cancel=cancel)
    assert res.stopped_by == "cancel"
    assert res.generations_done == 2 and seen == [1, 2]


def test_cache_hit_and_warm_start(problem, tmp_path):
    vehicle, task = problem
    cache = ResultCache(tmp_path)
    first = optimize(vehicle, task, vehicle.baseline_configuration, _small(), cache=cache)
    assert not first.cached
    # A new cache object on the same directory: the hit comes from disk.
    again = optimize(vehicle, task, vehicle.baseline_configuration, _small(),
                     cache=ResultCache(tmp_path))
    assert again.cached
    assert_allclose(again.best.to_vector(), first.best.to_vector(), rtol=1e-12)
    # Another seed is a miss, but starts from the cached best, so it cannot end worse.
    other = optimize(vehicle, task, vehicle.baseline_configuration,
                     _small(seed=11, generations=1), cache=cache)
    assert not other.cached
    assert other.best_fitness.objective <= first.best_fitness.objective + 1e-12


def test_nsga2_front_is_non_dominated_and_holds_the_choice(problem):
    vehicle, task = problem
    res = optimize(vehicle, task, vehicle.baseline_configuration, _small(algorithm="nsga2"))
    front = res.pareto
    assert len(front) >= 1
    for i in range(len(front)):
        others = np.delete(front, i, axis=0)
        dominated = np.any(np.all(others <= front[i], axis=1) & np.any(others < front[i], axis=1))
        assert not dominated
    s = _small()
    weighted = s.w_track * front[:, 0] + s.w_energy * front[:, 1]
    assert res.best_fitness.objective == pytest.approx(weighted.min(), rel=1e-9) or (
        res.best_fitness.objective <= res.current_fitness.objective)


def test_divergent_candidates_are_penalised_not_fatal(problem):
    vehicle, task = problem
    x = vehicle.baseline_configuration.to_vector()
    n = vehicle.thrusters.n
    wild = x.copy()
    wild[2 * n:2 * n + 6] = 1e6  # absurd K_p: thrust bangs between its bounds
    wild[2 * n + 6:2 * n + 12] = 0.0
    nan = x.copy()
    nan[2 * n] = np.nan
    f_track, f_energy, total, r, done = Scorer(vehicle, task, OptimizerSettings()).objectives(
        np.array([x, wild, nan]))
    assert done == 3
    assert np.all(np.isfinite(total))
    assert r.saturation[1] > 0.5 and total[1] > total[0] + 1.0
    assert r.diverged[2] and total[2] > 1e3


@pytest.mark.parametrize("field,value", [
    ("population", 2), ("population", 10**6), ("generations", 0), ("deadline", -1.0),
    ("seed", -5), ("algorithm", "pso"), ("population", 8.5), ("w_track", float("nan")),
])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        OptimizerSettings(**{field: value})
