"""Optimizer deadlines hold with both cores busy (slow tier: a heavy-load test).

The bound: an answer within the deadline + 10 %, or + 0.5 s when that is larger
(issue: population 10,000 with a 2 s deadline answered in 10.3 s; 50 requests of
0.5 s, worst 10.3 s). Both cores are kept busy by two spinning processes at the
same priority as the search for the whole test. The task is the heavy case: the
survey at 50 Hz (5,019 control steps), K = 8 plants with the corner validation, so
a single batch of the search takes a large part of a second on a loaded core: the
deadline must be seen inside the batches (the kernels' stop flag), and the work
after the search must fit in what the search leaves it.

* ``optimize`` in-process: population 10,000 with a 2 s deadline, then ten
  requests of population 10,000 with 0.5 s deadlines, each within its bound;
* the optimizer node (in-process, ``nice`` 0 like the search here), asked over DDS
  by a client: population 10,000, 2 s, answered within the bound at the client.
"""

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import optimizer_in_thread

from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import OptimizerSettings, optimize
from auv_reconfig.ros import conversions as cv
from auv_reconfig_interfaces.msg import PropulsionConfig, TaskSpec
from auv_reconfig_interfaces.srv import Reconfigure

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent


def bound(deadline):
    """Latest acceptable answer, s: deadline + 10 %, or + 0.5 s when that is larger."""
    return deadline + max(0.1 * deadline, 0.5)


@pytest.fixture(scope="module")
def survey():
    mission = load_mission(REPO / "config/missions/tidal_turbine.yaml")
    return mission.vehicle, dataclasses.replace(mission.task("survey"), dt=0.02)


@pytest.fixture
def busy():
    """Both cores kept busy by spinning processes (as many as cores), at this priority."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(os.cpu_count() or 2)]
    time.sleep(0.5)
    yield
    for p in spinners:
        p.kill()
        p.wait(timeout=10)


def _settings(population, deadline, seed=1, generations=40):
    return OptimizerSettings(population=population, generations=generations,
                             deadline=deadline, seed=seed, ensemble=8)


def test_deadlines_hold_at_population_10000_with_both_cores_busy(survey, busy):
    vehicle, task = survey
    base = vehicle.baseline_configuration
    optimize(vehicle, task, base, _settings(8, 0.0, generations=1))  # kernels loaded
    walls = []
    for deadline, seed in [(2.0, 1)] + [(0.5, s) for s in range(2, 12)]:
        t0 = time.perf_counter()
        res = optimize(vehicle, task, base, _settings(10_000, deadline, seed))
        wall = time.perf_counter() - t0
        walls.append((deadline, wall))
        assert res.stopped_by == "deadline"
        assert res.best_ensemble.objective <= res.current_ensemble.objective
    print("deadline, answer s:", [(d, round(w, 2)) for d, w in walls])
    late = [(d, round(w, 2)) for d, w in walls if w > bound(d)]
    assert not late, f"answers after their bound (deadline, s): {late}; all: {walls}"


@pytest.mark.ros
def test_the_optimizer_node_answers_in_time_with_both_cores_busy(survey, busy):
    vehicle, task = survey
    with optimizer_in_thread("deadline_client") as (node, client_node, cex):
        client = client_node.create_client(Reconfigure, "/optimizer/reconfigure")
        assert client.wait_for_service(timeout_sec=30.0)
        req = Reconfigure.Request()
        req.task = cv.task_to_msg(task, TaskSpec)
        req.current = cv.config_to_msg(vehicle.baseline_configuration, PropulsionConfig)
        req.vehicle = vehicle.name
        req.population, req.generations, req.deadline, req.seed = 10_000, 40, 2.0, 1
        req.ensemble = 8
        t0 = time.monotonic()
        future = client.call_async(req)
        cex.spin_until_future_complete(future, timeout_sec=60.0)
        wall = time.monotonic() - t0
        assert future.done(), "no answer"
        res = future.result()
        assert res.success, res.message
        assert res.stopped_by == "deadline", res.message
        assert wall <= bound(req.deadline), f"answered after {wall:.2f} s: {res.message}"
