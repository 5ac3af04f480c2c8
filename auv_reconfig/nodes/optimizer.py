"""Optimizer node: serves ``/optimizer/reconfigure`` with the GA of ``core.optimizer``.

The service callback runs in its own reentrant callback group on a
``MultiThreadedExecutor``, so while the GA works (compiled rollouts that release
the GIL) the node keeps answering: parameter services, progress publication and
further requests.

Busy policy: one optimisation at a time. A request arriving while one runs is
refused at once (``success = false``, ``message = 'busy: optimising <task> since
<UTC time> (<s> s)'``) rather than queued: the only client, the supervisor, asks
at task changes and must decide itself whether to wait, retry or go on with
the current configuration; a queue would only hide that the answer is late.

Requests are validated before any work (task fields, thruster count and angle
bounds of ``current`` against this node's vehicle, the vehicle name, GA budget);
a bad one gets ``success = false`` and a message naming the field. Progress
(``/optimizer/progress``) is published after every generation.
"""

import threading
import time
from datetime import UTC, datetime

import numba
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from auv_reconfig.core import optimizer as core_optimizer
from auv_reconfig.core.tasks import Task
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import names
from auv_reconfig.ros.params import Param, declare, resolve_path
from auv_reconfig.ros.qos import STATUS_QOS
from auv_reconfig.ros.runner import run
from auv_reconfig_interfaces.msg import OptimizerProgress, PropulsionConfig, TaskFitness
from auv_reconfig_interfaces.srv import Reconfigure

PARAMS = [
    Param('vehicle_file', 'config/vehicles/rsm.yaml', 'vehicle YAML the GA simulates',
          read_only=True),
    Param('threads', 2, 'numba threads for the batched rollout (0: all cores); the lockstep '
          'loop holds its real-time factor beside two GA threads on two cores', lo=0, hi=256),
    Param('algorithm', 'ga', 'search algorithm: ga or nsga2',
          check=lambda v: None if v in core_optimizer.ALGORITHMS else
          f'algorithm: must be one of {", ".join(core_optimizer.ALGORITHMS)}, got {v!r}'),
    Param('w_track', 1.0, 'weight of the tracking objective', lo=0.0, hi=1e6),
    Param('w_energy', 0.5, 'weight of the energy objective', lo=0.0, hi=1e6),
    Param('cache', True, 'reuse earlier results for the same vehicle, task and budget'),
]


class OptimizerNode(Node):
    """The reconfiguration service (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('optimizer', **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        self.settings = dict(algorithm=p['algorithm'], w_track=float(p['w_track']),
                             w_energy=float(p['w_energy']))
        core_optimizer.OptimizerSettings(**self.settings)  # one-line error on bad weights
        self.threads = int(p['threads'])
        self.cache = core_optimizer.ResultCache() if p['cache'] else None
        self._lock = threading.Lock()
        self._busy = None  # (task name, UTC start, monotonic start)
        self._cancel = threading.Event()
        self._warm_up()
        self.pub = self.create_publisher(OptimizerProgress, names.private_topic('progress'),
                                         STATUS_QOS)
        self.group = ReentrantCallbackGroup()
        srv = self.create_service(Reconfigure, names.private_topic(names.RECONFIGURE),
                                  self._on_request, callback_group=self.group)
        self.get_logger().info(f'serving {srv.srv_name} for {self.vehicle.name} '
                               f'({self.threads or numba.config.NUMBA_NUM_THREADS} threads)')

    def _warm_up(self):
        """Load the compiled rollout now, not at the first request."""
        base = self.vehicle.baseline_configuration
        task = Task(name='warm_up', kind='station_keeping', dt=0.05, duration=0.5,
                    start=(0.0, 0.0, 5.0), goal=(0.0, 0.0, 5.0), speed=0.3)
        self._set_threads()
        core_optimizer.evaluate(self.vehicle, task, [base])

    def _set_threads(self):
        # numba's thread count is per calling thread: set it where the GA runs.
        n = self.threads or numba.config.NUMBA_NUM_THREADS
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))

    def _on_change(self, new):
        settings = dict(self.settings)
        for key in ('algorithm', 'w_track', 'w_energy'):
            if key in new:
                settings[key] = new[key]
        try:
            core_optimizer.OptimizerSettings(**settings)
        except ValueError as exc:
            return str(exc)
        self.settings = settings
        if 'threads' in new:
            self.threads = int(new['threads'])
        if 'cache' in new:
            self.cache = core_optimizer.ResultCache() if new['cache'] else None
        return None

    # -- service -------------------------------------------------------------------
    def _validate(self, request):
        """(task, current config, settings) of a request; ValueError naming the field."""
        if request.vehicle and request.vehicle != self.vehicle.name:
            raise ValueError(f'vehicle: this optimizer simulates {self.vehicle.name!r}, got '
                             f'{request.vehicle!r}')
        task = cv.task_from_msg(request.task)
        current = cv.config_from_msg(request.current, self.vehicle)
        settings = core_optimizer.OptimizerSettings(
            population=int(request.population), generations=int(request.generations),
            deadline=float(request.deadline), seed=int(request.seed), **self.settings)
        return task, current, settings

    def _on_request(self, request, response):
        if not self._lock.acquire(blocking=False):
            # The holder may not have written _busy yet (or has just cleared it).
            name, since, t0 = self._busy or ('another task', 'just now', time.monotonic())
            response.success = False
            response.message = (f'busy: optimising {name} since {since} '
                                f'({time.monotonic() - t0:.1f} s)')
            self.get_logger().warn(f'refused a request for {request.task.name!r}: '
                                   f'{response.message}')
            return response
        try:
            self._busy = (request.task.name,
                          datetime.now(UTC).strftime('%H:%M:%S.%f')[:-3] + 'Z',
                          time.monotonic())
            return self._optimise(request, response)
        finally:
            self._busy = None
            self._lock.release()

    def _optimise(self, request, response):
        t0 = time.monotonic()
        try:
            task, current, settings = self._validate(request)
        except ValueError as exc:
            response.success = False
            response.message = f'invalid request: {exc}'
            self.get_logger().error(response.message)
            return response
        self.get_logger().info(f'optimising {task.name} ({task.kind}, {task.steps} steps): '
                               f'population {settings.population}, generations '
                               f'{settings.generations}, deadline {settings.deadline} s, '
                               f'seed {settings.seed}')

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

        self._set_threads()
        kwargs = {'cache': self.cache} if self.cache is not None else {}
        try:
            result = core_optimizer.optimize(self.vehicle, task, current, settings,
                                             progress=progress, cancel=self._cancel, **kwargs)
        except ValueError as exc:
            response.success = False
            response.message = f'optimisation failed: {exc}'
            self.get_logger().error(response.message)
            return response
        best = result.best.renamed(f'{task.name}_optimised')
        response.success = True
        response.chosen = cv.config_to_msg(best, PropulsionConfig)
        response.chosen_fitness = cv.fitness_to_msg(result.best_fitness, TaskFitness)
        response.current_fitness = cv.fitness_to_msg(result.current_fitness, TaskFitness)
        response.generations_done = int(result.generations_done)
        response.evaluations = int(result.evaluations)
        response.wall_time = float(result.wall_time)
        response.cached = bool(result.cached)
        old, new = result.current_fitness.objective, result.best_fitness.objective
        response.message = (f'{task.name}: objective {old:.4g} -> {new:.4g}, rms '
                            f'{result.current_fitness.rms:.4f} -> {result.best_fitness.rms:.4f} '
                            f'm, in {result.generations_done} generations '
                            f'({result.evaluations} evaluations, {result.wall_time:.2f} s'
                            f'{", cached" if result.cached else ""})')
        self.get_logger().info(response.message)
        return response

    def close(self):
        """Stop a running optimisation (it returns its best so far)."""
        self._cancel.set()


def main(args=None):
    """Run the optimizer node on a multi-threaded executor."""
    return run(OptimizerNode, args, executor_factory=lambda: MultiThreadedExecutor(
        num_threads=4), name='optimizer')


if __name__ == '__main__':
    raise SystemExit(main())
