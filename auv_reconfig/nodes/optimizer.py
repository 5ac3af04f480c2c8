"""Optimizer node: serves ``~/reconfigure``, the live refinement of ``core.refinement``.

A request names the configuration to refine (a mission's plan entry, or what
flies): the GA of ``core.optimizer`` searches from it at the request's
``search_rate_hz``, then the baseline and the search's best are scored at the
task's own rate on the same plants, and the answer is the refinement only when
it wins there (``improved``), else the baseline: never worse than what was given.

The service callback runs in its own reentrant callback group on a
``MultiThreadedExecutor``, so while the GA works (compiled rollouts that release
the GIL) the node keeps answering: parameter services, progress publication,
``~/cancel`` and further requests. The search runs at a lower OS priority
(``nice``) than the control loop's processes, so it takes only the CPU the loop
leaves.

Requests: the task (or the rest of one: ``task.start_time``, ``start_state``),
the configuration flying now, the budget and the robust settings — a 0 in
population, generations, ensemble or beta means this node's parameter of that
name, a deadline of 0 none of the request's own (so ``max_deadline``, the cap of
every search, is its deadline) — and the known thruster health (a stuck or dead
thruster's genes are held and every candidate is flown with that health). A
request is validated before any work (task fields through the mission loader's
rules, thruster count and angle bounds of ``current`` against this node's
vehicle, the vehicle name, the budget through ``settings.BUDGET_LIMITS``); a
bad one gets ``success = false`` and a message naming the field. An answer
whose configuration diverges on the nominal model is ``success = false`` too,
with the reason.

Busy policy: one optimisation at a time. The mission's own requests
(``priority`` 1, the supervisor's) are never locked out: one that finds a
lower-priority search running stops it (that caller gets its best so far at
once, stopped by ``preempted``) and is served. Any other request arriving while
one runs is refused at once (``success = false``, ``message = 'busy: optimising
<task> since <UTC time> (<s> s)'``) rather than queued: the client decides
itself whether to wait, cancel (``~/cancel``, std_srvs/Trigger: the running
search returns its best so far within one evaluation chunk) or go on. (Queued
behind a user's call instead, a mission's refinement could miss its task.) Progress
(``~/progress``) is published after every generation.
"""

import math
import os
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import numba
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from std_srvs.srv import Trigger

from auv_reconfig.core import defaults
from auv_reconfig.core import optimizer as core_optimizer
from auv_reconfig.core.refinement import refine
from auv_reconfig.core.settings import BUDGET_LIMITS, check_budget, check_choice
from auv_reconfig.core.tasks import Task
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare, resolve_path
from auv_reconfig.ros.qos import STATUS_QOS
from auv_reconfig.ros.runner import entry, run
from auv_reconfig_interfaces.msg import (
    EnsembleFitness,
    OptimizerProgress,
    PropulsionConfig,
    TaskFitness,
)
from auv_reconfig_interfaces.srv import Reconfigure


def _choice(name):
    return lambda v: check_choice(name, v)


def _limits(name):
    kind, lo, hi = BUDGET_LIMITS[name]
    return {'lo': lo, 'hi': hi}


PARAMS = [
    Param('vehicle_file', defaults.VEHICLE, 'vehicle YAML the GA simulates',
          read_only=True),
    Param('threads', 2, 'numba threads for the batched rollout (0: all cores); the search '
          'runs at the lower priority set by nice, so the loop keeps its rate', lo=0, hi=256),
    Param('nice', 10, 'OS priority increment of the search (0..19; higher = politer to the '
          'control loop)', lo=0, hi=19, read_only=True),
    Param('algorithm', 'ga', 'search algorithm: ga or nsga2', check=_choice('algorithm')),
    Param('w_track', 1.0, 'weight of the tracking objective', lo=0.0, hi=1e6),
    Param('w_energy', 0.5, 'weight of the energy objective', lo=0.0, hi=1e6),
    Param('population', defaults.POPULATION, 'GA population when a request says 0',
          **_limits('population')),
    Param('generations', defaults.GENERATIONS, 'GA generations when a request says 0',
          **_limits('generations')),
    Param('max_deadline', 30.0, 'wall s any search may take at most: the cap of every '
          'request, and so the deadline of one with none (0)', lo=0.1,
          hi=BUDGET_LIMITS['deadline'][2]),
    Param('ensemble', 8, 'truth plants each candidate is flown on when a request says 0 '
          '(1: the nominal model alone)', **_limits('ensemble')),
    Param('beta', 1.0, 'weight of the worst member in J = mean + beta * worst when a request '
          'says 0 (with aggregate cvar: the tail fraction)', lo=1e-6, hi=100.0),
    Param('aggregate', 'mean_worst', 'robust aggregate: mean_worst or cvar',
          check=_choice('aggregate')),
    Param('sampling', 'lhs', 'how the truth plants are drawn: lhs (Latin hypercube over the '
          'uncertainty block), uniform, corners or mixed', check=_choice('sampling')),
    Param('validate', 'corners', 'with an ensemble: check the best candidates on every corner '
          'of the uncertainty block too and answer with the best of them (corners), or not '
          '(none)', check=_choice('validate')),
    Param('cache', True, 'reuse earlier results for the same vehicle, task and budget'),
]
_SETTINGS = ('algorithm', 'w_track', 'w_energy', 'aggregate', 'sampling', 'validate')
PREEMPT_WAIT = 5.0  # s a mission request waits for a preempted search to answer


def thread_ids():
    """Native ids of this process's threads now (empty where the OS does not list them)."""
    tasks = Path('/proc/self/task')
    return {int(t.name) for t in tasks.iterdir()} if tasks.is_dir() else set()


def renice_threads(niceness, keep=()):
    """Give this process's threads but those in ``keep`` the niceness ``niceness``.

    On Linux ``setpriority`` on a thread id sets that thread alone, and a thread
    started later inherits its creator's; the calling thread is always set.
    Elsewhere the process's own niceness is raised (POSIX semantics).
    """
    tids = thread_ids()
    if not tids:
        os.nice(max(0, niceness - os.nice(0)))
        return
    for tid in (tids - set(keep)) | {threading.get_native_id()}:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, niceness)
        except ProcessLookupError:
            pass  # the thread ended meanwhile


class OptimizerNode(SuiteNode):
    """The reconfiguration service (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.OPTIMIZER, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change, check=self._check)
        self.p = dict(p)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        # At least this politeness (a process is never made greedier, nor niced twice),
        # set once the warm-up has loaded the kernels at full priority (a restarted
        # optimizer is back in seconds even beside a busy loop), on the search's threads:
        # this one, numba's workers and those started later. The middleware's, started
        # with the context, keep their priority: requests and discovery are not starved.
        self.nice = max(int(p['nice']), os.nice(0))
        middleware = thread_ids() - {threading.get_native_id()}
        self.cache = core_optimizer.ResultCache() if p['cache'] else None
        self._lock = threading.Lock()
        self._busy = None  # (task name, UTC start, monotonic start, priority)
        self._preempted = False  # the running search was stopped for a mission request
        self._cancel = threading.Event()
        self._warm_up()
        renice_threads(self.nice, keep=middleware)
        self.group = ReentrantCallbackGroup()
        srv = self.create_service(Reconfigure, names.private_topic(names.RECONFIGURE),
                                  self._on_request, callback_group=self.group)
        self.create_service(Trigger, names.private_topic(names.CANCEL), self._on_cancel,
                            callback_group=self.group)
        # Last: a supervisor takes a new progress publisher for a new optimizer process and
        # sends it what the old one took with it, so the services must be there before it.
        self.pub = self.create_publisher(OptimizerProgress, names.private_topic(names.PROGRESS),
                                         STATUS_QOS)
        self.get_logger().info(
            f'serving {self.resolve_service_name(srv.srv_name)} for {self.vehicle.name} '
            f'({self._threads()} threads, '
            f'nice {self.nice}; defaults: population {p["population"]}, generations '
            f'{p["generations"]}, ensemble {p["ensemble"]}, beta {p["beta"]}, max deadline '
            f'{p["max_deadline"]} s)')

    def _threads(self):
        n = int(self.p['threads']) or numba.config.NUMBA_NUM_THREADS
        return min(n, numba.config.NUMBA_NUM_THREADS)

    def _warm_up(self):
        """Load the compiled rollout now, not at the first request."""
        base = self.vehicle.baseline_configuration
        task = Task(name='warm_up', kind='station_keeping', dt=0.05, duration=0.5,
                    start=(0.0, 0.0, 5.0), goal=(0.0, 0.0, 5.0), speed=0.3)
        numba.set_num_threads(self._threads())
        core_optimizer.evaluate(self.vehicle, task, [base])

    def _check(self, new):
        merged = {k: new.get(k, self.p.get(k)) for k in _SETTINGS} if hasattr(self, 'p') \
            else {k: new[k] for k in _SETTINGS}
        try:
            core_optimizer.OptimizerSettings(**merged)
        except ValueError as exc:
            return str(exc)
        return None

    def _on_change(self, new):
        self.p.update(new)
        if 'cache' in new:
            self.cache = core_optimizer.ResultCache() if new['cache'] else None

    # -- service -------------------------------------------------------------------
    def _validate(self, request):
        """(task, config, settings, health, x0, search rate); ValueError naming the field."""
        if request.vehicle and request.vehicle != self.vehicle.name:
            raise ValueError(f'vehicle: this optimizer simulates {self.vehicle.name!r}, got '
                             f'{request.vehicle!r}')
        task = cv.task_from_msg(request.task)
        current = cv.config_from_msg(request.current, self.vehicle)
        health = cv.health_from_request(request, self.vehicle)
        x0 = list(request.start_state)
        if x0 and len(x0) != 12:
            raise ValueError(f'start_state: needs 12 numbers (eta, nu) or none, got {len(x0)}')
        if not all(math.isfinite(v) for v in x0):
            raise ValueError(f'start_state: must be finite, got {x0}')
        p = self.p
        deadline = float(request.deadline) or float(p['max_deadline'])
        # The budget table's rule first (as for the CLI), then the cap of this node.
        why = check_budget('deadline', deadline)
        if why:
            raise ValueError(why)
        settings = core_optimizer.OptimizerSettings(
            population=int(request.population) or int(p['population']),
            generations=int(request.generations) or int(p['generations']),
            deadline=min(deadline, float(p['max_deadline'])), seed=int(request.seed),
            ensemble=int(request.ensemble) or int(p['ensemble']),
            beta=float(request.beta) or float(p['beta']),
            **{k: p[k] for k in _SETTINGS})
        rate = float(request.search_rate_hz)
        if rate and not (math.isfinite(rate) and 1.0 <= rate <= 1000.0):
            raise ValueError(f'search_rate_hz: must be 0 (the task\'s rate) or in [1, 1000] Hz, '
                             f'got {rate}')
        return task, current, settings, health, (x0 or None), rate

    def _on_cancel(self, request, response):
        busy = self._busy
        if busy is None:
            response.success = False
            response.message = 'nothing to cancel: no search is running'
        else:
            self._cancel.set()
            response.success = True
            response.message = f'cancelling the search for {busy[0]} (it answers with its best)'
        return response

    def _on_request(self, request, response):
        priority = int(request.priority)
        if not self._lock.acquire(blocking=False):
            busy = self._busy
            if busy is not None and priority > busy[3]:
                # The mission's own request stops a lower one: that search answers with
                # its best so far within a chunk, and this one gets the optimizer.
                self._preempted = True
                self._cancel.set()
                self.get_logger().warn(f'{request.task.name!r} (priority {priority}) preempts '
                                       f'the search for {busy[0]} (priority {busy[3]})')
                got = self._lock.acquire(timeout=PREEMPT_WAIT)
            else:
                got = False
            if not got:
                # The holder may not have written _busy yet (or has just cleared it).
                name, since, t0, _ = busy or ('another task', 'just now', time.monotonic(), 0)
                response.success = False
                response.message = (f'busy: optimising {name} since {since} '
                                    f'({time.monotonic() - t0:.1f} s)')
                self.get_logger().warn(f'refused a request for {request.task.name!r}: '
                                       f'{response.message}')
                return response
        try:
            self._cancel.clear()
            self._preempted = False
            self._busy = (request.task.name,
                          datetime.now(UTC).strftime('%H:%M:%S.%f')[:-3] + 'Z',
                          time.monotonic(), priority)
            return self._optimise(request, response)
        finally:
            self._busy = None
            self._lock.release()

    def _optimise(self, request, response):
        t0 = time.monotonic()
        try:
            task, current, settings, health, x0, search_rate = self._validate(request)
        except ValueError as exc:
            response.success = False
            response.message = f'invalid request: {exc}'
            self.get_logger().error(response.message)
            return response
        faults = '' if not health.any_fault else \
            f', health {health.to_dict(self.vehicle.thrusters.names)}'
        self.get_logger().info(
            f'optimising {task.name} ({task.kind}, {task.steps} steps from t = '
            f'{task.start_time:g} s): population {settings.population}, generations '
            f'{settings.generations}, ensemble {settings.ensemble}, beta {settings.beta}, '
            f'deadline {settings.deadline} s, seed {settings.seed}{faults}')

        def progress(generation, generations, evaluations, best):
            msg = OptimizerProgress()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = cv.WORLD_FRAME
            msg.task_name = task.name
            msg.generation = int(generation)
            msg.generations = int(generations)
            msg.evaluations = int(evaluations)
            msg.best_objective = float(best.objective)
            msg.best_tracking_rms = float(best.rms)
            msg.best_energy = float(best.energy)
            msg.elapsed = time.monotonic() - t0
            self.pub.publish(msg)

        numba.set_num_threads(self._threads())  # per calling thread: set where the GA runs
        try:
            ref = refine(self.vehicle, task, current, settings, search_rate,
                         progress=progress, cancel=self._cancel, cache=self.cache,
                         health=health, x0=x0,
                         hold_tracking_point=bool(request.hold_tracking_point))
        except ValueError as exc:
            response.success = False
            response.message = f'optimisation failed: {exc}'
            self.get_logger().error(response.message)
            return response
        result = ref.search
        if self._preempted and result.stopped_by == 'cancel':
            result.stopped_by = 'preempted'
        best = ref.config.renamed(f'{task.name}_refined' if ref.improved else current.name)
        fb, fc = ref.refined_fitness if ref.improved else ref.baseline_fitness, \
            ref.baseline_fitness
        response.chosen = cv.config_to_msg(best, PropulsionConfig)
        response.improved = bool(ref.improved)
        response.chosen_fitness = cv.fitness_to_msg(fb, TaskFitness)
        response.current_fitness = cv.fitness_to_msg(fc, TaskFitness)
        response.chosen_ensemble = cv.ensemble_to_msg(
            ref.refined_ensemble if ref.improved else ref.baseline_ensemble, EnsembleFitness)
        response.current_ensemble = cv.ensemble_to_msg(ref.baseline_ensemble, EnsembleFitness)
        response.candidate_ensemble = cv.ensemble_to_msg(ref.refined_ensemble, EnsembleFitness)
        response.generations_done = int(result.generations_done)
        response.stopped_by = result.stopped_by
        response.evaluations = int(result.evaluations)
        response.wall_time = float(ref.wall_time)
        response.cached = bool(result.cached)
        rate = f'{search_rate:g} Hz search, ' if search_rate else ''
        summary = (f'{task.name}: objective {ref.baseline_score:.4g} (given) -> '
                   f'{ref.refined_score:.4g} (search\'s best) at {1.0 / task.dt:g} Hz on '
                   f'{ref.check_plants} plants, worst rms {ref.baseline_ensemble.worst_rms:.4f}'
                   f' -> {ref.refined_ensemble.worst_rms:.4f} m; '
                   f'{"refined" if ref.improved else "the given configuration kept"}; '
                   f'{rate}{result.generations_done} generations ({result.evaluations} '
                   f'evaluations, {ref.wall_time:.2f} s, stopped by {result.stopped_by}'
                   f'{", cached" if result.cached else ""})')
        if fb.diverged:
            response.success = False
            response.message = ('no usable configuration: it diverges on the nominal model; '
                                f'{summary}')
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = summary + ('; warning: it loses control on the nominal model'
                                      if fb.lost else '')
        self.get_logger().info(response.message)
        return response

    def close(self):
        """Stop a running optimisation (it returns its best so far), then close."""
        self._cancel.set()
        super().close()


def main(args=None):
    """Run the optimizer node on a multi-threaded executor."""
    return run(OptimizerNode, args, executor_factory=lambda: MultiThreadedExecutor(
        num_threads=4), name=names.OPTIMIZER)


console = entry(main)

if __name__ == '__main__':
    console()
