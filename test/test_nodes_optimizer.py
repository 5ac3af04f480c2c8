"""Optimizer node: validation of requests, refusal while busy, responsiveness, real GA answer.

The node runs in-process on a MultiThreadedExecutor spun in a thread, as in its
main(); a client node sends requests over DDS (loopback, the run's domain).
The busy tests swap the search (``core.refinement.optimize``) for one that blocks
until released (or cancelled), so "busy" is certain, not a race.
"""

import math
import threading
import time

import pytest
from geometry_msgs.msg import Point
from rclpy.parameter import Parameter
from ros_helpers import optimizer_in_thread

from auv_reconfig.core import optimizer as core_optimizer
from auv_reconfig.core import refinement
from auv_reconfig.core.tasks import Task
from auv_reconfig.ros import conversions as cv
from auv_reconfig_interfaces.msg import OptimizerProgress, PropulsionConfig, TaskSpec
from auv_reconfig_interfaces.srv import Reconfigure

pytestmark = pytest.mark.ros

TASK = Task(name='hold_short', kind='station_keeping', dt=0.05, duration=10.0,
            start=(0.0, 0.0, 5.0), goal=(0.5, 0.0, 5.0), speed=0.3, current=(0.1, 0.0, 0.0))


@pytest.fixture
def running():
    """(optimizer node, client node, client executor); the optimizer spins in a thread."""
    with optimizer_in_thread('test_client') as nodes:
        yield nodes


def make_request(vehicle, population=8, generations=2):
    req = Reconfigure.Request()
    req.task = cv.task_to_msg(TASK, TaskSpec)
    req.current = cv.config_to_msg(vehicle.baseline_configuration, PropulsionConfig)
    req.vehicle = vehicle.name
    req.population, req.generations, req.deadline, req.seed = population, generations, 0.0, 1
    return req


def call(client_node, cex, req, timeout=60.0):
    client = client_node.create_client(Reconfigure, '/optimizer/reconfigure')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(req)
    cex.spin_until_future_complete(future, timeout_sec=timeout)
    assert future.done(), 'no answer'
    return future.result()


def test_invalid_requests_get_a_clear_message(running):
    node, client_node, cex = running
    req = make_request(node.vehicle)
    req.current.azimuth = [0.0, 0.0]
    res = call(client_node, cex, req)
    assert not res.success
    assert res.message.startswith('invalid request: current.azimuth: needs 4 angles')
    req = make_request(node.vehicle, population=2)
    res = call(client_node, cex, req)
    assert not res.success and 'population' in res.message
    req = make_request(node.vehicle)
    req.task.kind = 'loop'
    assert 'task.kind' in call(client_node, cex, req).message
    req = make_request(node.vehicle)
    req.task.dt = 0.0
    assert 'task.dt' in call(client_node, cex, req).message
    req = make_request(node.vehicle)
    req.vehicle = 'bluerov2_heavy'
    assert 'vehicle' in call(client_node, cex, req).message
    req = make_request(node.vehicle)
    req.current.elevation = [0.0, 0.0, 3.0, 0.0]  # beyond +-90 deg
    assert 'current.elevation[2]' in call(client_node, cex, req).message


def test_real_ga_answer_and_progress(running):
    """The real optimiser answers; progress comes once per generation."""
    node, client_node, cex = running
    progress = []
    client_node.create_subscription(OptimizerProgress, '/optimizer/progress',
                                    progress.append, 10)
    res = call(client_node, cex, make_request(node.vehicle, population=8, generations=3))
    assert res.success, res.message
    chosen = cv.config_from_msg(res.chosen, node.vehicle, 'chosen')
    given = cv.config_from_msg(make_request(node.vehicle).current, node.vehicle)
    assert chosen.name == ('hold_short_refined' if res.improved else given.name)
    # Never worse than what was given, on the same plants at the task's rate.
    assert res.chosen_ensemble.objective <= res.current_ensemble.objective + 1e-12
    assert res.improved == (res.candidate_ensemble.objective < res.current_ensemble.objective)
    end = time.monotonic() + 5.0
    while len(progress) < res.generations_done and time.monotonic() < end:
        cex.spin_once(timeout_sec=0.05)
    assert [p.generation for p in progress][-1] == res.generations_done
    assert all(p.task_name == 'hold_short' and p.header.frame_id for p in progress)


def test_second_request_while_busy_is_refused(running, monkeypatch):
    node, client_node, cex = running
    release = threading.Event()
    started = threading.Event()
    real = core_optimizer.optimize

    def blocking(vehicle, task, current, settings, progress=None, cancel=None, **kwargs):
        started.set()
        release.wait(30.0)
        return real(vehicle, task, current, settings, progress=progress, cancel=cancel)

    monkeypatch.setattr(refinement, 'optimize', blocking)
    client = client_node.create_client(Reconfigure, '/optimizer/reconfigure')
    assert client.wait_for_service(timeout_sec=10.0)
    first = client.call_async(make_request(node.vehicle))
    end = time.monotonic() + 20.0
    while not started.is_set() and time.monotonic() < end:
        cex.spin_once(timeout_sec=0.05)
    assert started.is_set()
    t0 = time.monotonic()
    second = call(client_node, cex, make_request(node.vehicle), timeout=10.0)
    assert time.monotonic() - t0 < 5.0  # answered at once, not queued behind the GA
    assert not second.success
    assert second.message.startswith('busy: optimising hold_short since ')
    # The node stays responsive to parameter services while busy.
    from rcl_interfaces.srv import GetParameters

    params = client_node.create_client(GetParameters, '/optimizer/get_parameters')
    assert params.wait_for_service(timeout_sec=5.0)
    f = params.call_async(GetParameters.Request(names=['threads']))
    cex.spin_until_future_complete(f, timeout_sec=5.0)
    assert f.done()
    assert f.result().values[0].integer_value == node.get_parameter('threads').value
    release.set()
    cex.spin_until_future_complete(first, timeout_sec=60.0)
    assert first.done() and first.result().success, first.result().message


def test_the_missions_request_preempts_a_users_search(running, monkeypatch):
    """A user's call never locks the mission out: its search answers at once, preempted."""
    node, client_node, cex = running
    started = threading.Event()
    real = core_optimizer.optimize

    calls = []

    def blocking(vehicle, task, current, settings, progress=None, cancel=None, **kwargs):
        calls.append(task.name)
        if len(calls) == 1:  # the user's search: it runs until something stops it
            started.set()
            end = time.monotonic() + 30.0
            while not cancel.is_set() and time.monotonic() < end:
                time.sleep(0.01)
        return real(vehicle, task, current, settings, progress=progress, cancel=cancel)

    monkeypatch.setattr(refinement, 'optimize', blocking)
    client = client_node.create_client(Reconfigure, '/optimizer/reconfigure')
    assert client.wait_for_service(timeout_sec=10.0)
    users = client.call_async(make_request(node.vehicle))
    end = time.monotonic() + 20.0
    while not started.is_set() and time.monotonic() < end:
        cex.spin_once(timeout_sec=0.05)
    assert started.is_set()
    started.clear()
    mine = make_request(node.vehicle)
    mine.priority = 1
    t0 = time.monotonic()
    missions = client.call_async(mine)
    cex.spin_until_future_complete(users, timeout_sec=20.0)
    assert users.done() and users.result().success, users.result().message
    assert users.result().stopped_by == 'preempted'
    assert time.monotonic() - t0 < 10.0  # not after the 30 s the user's search would take
    cex.spin_until_future_complete(missions, timeout_sec=60.0)
    assert missions.done() and missions.result().success, missions.result().message
    assert missions.result().stopped_by != 'preempted' and len(calls) == 2


def test_deadline_holds_for_a_population_of_10000(running):
    """A huge generation is cut inside its batches: the answer comes by deadline + 1 s."""
    node, client_node, cex = running
    req = make_request(node.vehicle, population=10000, generations=40)
    req.deadline = 2.0
    t0 = time.monotonic()
    res = call(client_node, cex, req)
    wall = time.monotonic() - t0
    assert res.stopped_by == 'deadline', res.message
    assert res.success, res.message
    assert wall <= req.deadline + 1.0, f'answered after {wall:.2f} s'
    assert res.wall_time <= req.deadline + 1.0


def test_zero_budget_fields_mean_the_node_defaults(running):
    """population, generations, deadline, ensemble and beta 0: the node's parameters."""
    node, client_node, cex = running
    node.set_parameters([Parameter('population', value=8), Parameter('generations', value=2),
                         Parameter('ensemble', value=3)])
    req = make_request(node.vehicle)
    req.population = req.generations = req.ensemble = 0
    req.deadline = req.beta = 0.0
    res = call(client_node, cex, req)
    assert res.success, res.message
    assert res.stopped_by == 'generations' and res.generations_done == 2
    # The answer is scored against the given configuration on the check plants: the
    # node's 3 plants and every corner of the uncertainty block.
    from auv_reconfig.core.uncertainty import corners

    v = node.vehicle
    assert res.chosen_ensemble.members == 3 + len(corners(v.uncertainty, v.thrusters.n))


def test_an_angle_typed_at_a_bound_with_four_decimals_is_the_bound(running):
    """90 deg typed as 1.5708 rad is accepted (within 1e-4 rad of the bound), 1.58 is not."""
    node, client_node, cex = running
    req = make_request(node.vehicle)
    req.current.elevation = [0.0, 0.0, 1.5708, 0.0]
    res = call(client_node, cex, req)
    assert res.success, res.message
    req.current.elevation = [0.0, 0.0, 1.58, 0.0]
    res = call(client_node, cex, req)
    assert not res.success
    # Enough digits to see why: the value and the bound to seven significant digits.
    assert 'current.elevation[2]: 1.58 rad' in res.message and '1.570796]' in res.message


def test_cancel_stops_a_running_search(running):
    from std_srvs.srv import Trigger

    node, client_node, cex = running
    client = client_node.create_client(Reconfigure, '/optimizer/reconfigure')
    cancel = client_node.create_client(Trigger, '/optimizer/cancel')
    assert client.wait_for_service(timeout_sec=10.0) and cancel.wait_for_service(10.0)
    req = make_request(node.vehicle, population=64, generations=100000)
    req.deadline = 60.0
    progress = []
    client_node.create_subscription(OptimizerProgress, '/optimizer/progress',
                                    progress.append, 10)
    future = client.call_async(req)
    end = time.monotonic() + 30.0
    while not progress and time.monotonic() < end:  # the search is running
        cex.spin_once(timeout_sec=0.05)
    assert progress
    t0 = time.monotonic()
    ack = cancel.call_async(Trigger.Request())
    cex.spin_until_future_complete(ack, timeout_sec=10.0)
    assert ack.result().success, ack.result().message
    cex.spin_until_future_complete(future, timeout_sec=30.0)
    assert future.done()
    res = future.result()
    assert res.stopped_by == 'cancel'
    assert time.monotonic() - t0 < 10.0
    # The node takes requests again at once.
    assert call(client_node, cex, make_request(node.vehicle)).success


def test_conversions_round_trip_a_task():
    back = cv.task_from_msg(cv.task_to_msg(TASK, TaskSpec))
    assert back == TASK
    msg = cv.task_to_msg(TASK, TaskSpec)
    msg.center = Point(x=math.inf, y=0.0, z=0.0)
    with pytest.raises(ValueError, match='task.center'):
        cv.task_from_msg(msg)



RENICE = """
import os, threading, time
from pathlib import Path
from auv_reconfig.nodes.optimizer import renice_threads, thread_ids
start = os.nice(0)
ready = threading.Event()
def sleeper():
    ready.set()
    time.sleep(2.0)
threading.Thread(target=sleeper, daemon=True).start()
ready.wait()
kept = thread_ids() - {threading.get_native_id()}
worker = threading.Thread(target=sleeper, daemon=True)
worker.start()  # before the renice, not kept: a numba worker started by the warm-up
renice_threads(7, keep=kept)
later = threading.Thread(target=sleeper, daemon=True)
later.start()
time.sleep(0.2)
print('start', start)
for task in sorted(Path('/proc/self/task').iterdir()):
    nice = (task / 'stat').read_text().rsplit(')', 1)[1].split()[16]  # field 19
    print(int(task.name) in kept, nice)
"""


def test_renice_reaches_the_search_threads_not_the_middlewares():
    """The warm-up's workers, the main thread and later threads go to nice 7; kept ones stay."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-c', RENICE], capture_output=True, text=True,
                         timeout=60, check=True).stdout.splitlines()
    (_, start), *rows = [line.split() for line in out]
    assert sorted(n for k, n in rows if k == 'False') == ['7', '7', '7'], out
    assert {n for k, n in rows if k == 'True'} == {start} and start != '7', out
