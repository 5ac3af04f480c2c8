"""GA optimiser: determinism, anytime behaviour, caching, warm start, validation.

Runs on a shortened hover task with a small budget so the tier stays fast; the
full-budget figures come from ``make bench`` and ``make results``.
"""

import dataclasses
import threading
import time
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
    assert list(done) == [0, 1, 2]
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


# -- a deadline or a cancel inside a batch --------------------------------------------------
@pytest.mark.parametrize("kernel", ["vector", "scalar"])
def test_the_kernels_stop_inside_a_batch_and_the_rest_is_unchanged(problem, kernel):
    """A flag set while a batch runs ends it within STOP_EVERY steps per lane.

    The lanes it stopped say so (``stopped``); every lane it did not stop has exactly
    the figures of a run without the flag (lanes are independent of their neighbours).
    """
    from auv_reconfig.core.ga import SearchSpace, latin_hypercube
    from auv_reconfig.core.kernels import STATUS_STOPPED, STOP_EVERY, no_stop
    from auv_reconfig.core.rollout import Rollout

    vehicle, _ = problem
    # A batch of about a second on a quiet machine (the whole survey at 50 Hz), stopped
    # a tenth of the way through.
    mission = load_mission(REPO / "config/missions/tidal_turbine.yaml")
    task = dataclasses.replace(mission.task("survey"), dt=0.02)
    space = SearchSpace(vehicle.search, vehicle.baseline_configuration.to_vector(),
                   vehicle.thrusters.n, None)
    x = space.full(latin_hypercube(space, 1024 if kernel == "vector" else 256,
                                   np.random.default_rng(5)))
    # A lane of the first block (the first the kernels run) that ends at its first step.
    x[3, 2 * vehicle.thrusters.n] = np.nan
    rollout = Rollout(vehicle, task, kernel=kernel)
    t0 = time.perf_counter()
    whole = rollout.run(x, stop=no_stop())
    took = time.perf_counter() - t0
    assert not whole.stopped.any()
    flag = np.ones(1, dtype=np.int64)  # set before the batch: every lane stops at once
    none = rollout.run(x, stop=flag)
    assert none.stopped.all() and not none.steps_done.any()
    flag[0] = 0
    timer = threading.Timer(0.1 * took, flag.__setitem__, (0, 1))  # early in the batch
    timer.start()
    part = rollout.run(x, stop=flag)
    timer.join()
    kept = ~part.stopped
    assert part.stopped.any()
    assert kept[3] and part.diverged[3]  # it ended before the stop
    assert np.all(part.steps_done[part.stopped] % STOP_EVERY == 0)
    for name in ("ise", "energy", "saturation", "steps_done", "final", "max_error"):
        assert np.array_equal(getattr(part, name)[kept], getattr(whole, name)[kept],
                              equal_nan=True), name
    assert STATUS_STOPPED not in (0.0, 1.0, 2.0)


def test_a_deadline_inside_the_first_batch_answers_with_the_configuration_in_use(problem):
    """No candidate scored whole before the deadline: the answer is what flies now, at once."""
    vehicle, task = problem
    # 1 ms: less than any lane's flight on any machine (a block of 8 lanes flies the 240
    # steps in about 0.3 ms on a quiet one, so a 50 ms deadline let whole blocks finish).
    settings = _small(population=2000, generations=40, deadline=0.001)
    # A process's first call loads the compiled kernels (0.3-0.6 s here), which no deadline
    # can cut; the optimizer node does it before it serves. Timed: the calls after it.
    optimize(vehicle, task, vehicle.baseline_configuration, settings)
    res = optimize(vehicle, task, vehicle.baseline_configuration, settings)
    assert res.stopped_by == "deadline" and res.generations_done == 0
    assert res.wall_time < 0.001 + 0.5
    assert np.array_equal(res.best.to_vector(), vehicle.baseline_configuration.to_vector())
    assert res.best_fitness == res.current_fitness


def test_the_alarm_rings_at_its_deadline_less_its_reserve_and_on_cancel():
    from auv_reconfig.core.optimizer import Alarm

    t0 = time.perf_counter()
    with Alarm(t0 + 0.3, reserve=lambda: 0.2) as alarm:
        while not alarm.rang:
            time.sleep(0.005)
        assert 0.1 <= time.perf_counter() - t0 < 0.2
    cancel = threading.Event()
    with Alarm(None, cancel) as alarm:
        assert not alarm.rang
        cancel.set()
        time.sleep(0.1)
        assert alarm.rang
    with Alarm() as alarm:  # neither: never rings, no thread
        time.sleep(0.05)
        assert not alarm.rang and alarm.due() is None
