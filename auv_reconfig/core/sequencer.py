"""The supervisor's mission logic as a plain class (no rclpy): hold, reconfigure, run, repeat.

Driven by the lockstep loop: ``step()`` is called with the measured state of
control step k and returns the reference of step k + 1 (the supervisor
publishes it one step ahead, so the controller never waits for it) plus the
actions the node must carry out (ask the optimizer, apply a configuration).
For each task, in order (the first at mission start):

1. ``request``: hold station at the task's start pose (reference static) and
   ask the optimizer for a configuration (the node does the call; it reports
   with ``answer()``, also on failure, timeout or absence).
2. ``apply``: the chosen configuration (or, on failure, the current one) goes
   out as thruster-angle setpoints and controller parameters; wait until the
   parameter changes are acknowledged (``pending`` back to 0) and the measured
   angles are within ``angle_tolerance`` of their targets.
3. ``settle``: hold at least ``settle_time`` s (≥ the controller's blend time)
   and until the new tracking point is within ``start_tolerance`` m of the
   start pose and the vehicle is at rest (|v| ≤ ``settle_speed`` m/s, |ω| ≤
   ``settle_rate`` rad/s) — or ``settle_timeout`` s passed — so the task starts
   as the optimiser's rollout starts it: on the reference, under control, with
   the thrusts at their command (the rollout's convention for the first step).
4. ``run``: the task's reference, step by step; tracking error and energy are
   accumulated with the rollout's definitions (``core.plant.TaskMetrics``).

Times are sim seconds unless named ``wall``.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .configuration import config_to_dict
from .plant import TaskMetrics, tracking_error

PHASES = ('request', 'apply', 'settle', 'run', 'done')


def mission_tasks(mission, control_rate_hz=0.0, task_count=0):
    """The mission's tasks, optionally at another control rate and only the first ``task_count``.

    The bring-up, the supervisor and the tests all build the task list here, so
    the distributed run and the in-process comparison simulate the same tasks.
    """
    tasks = list(mission.tasks)
    if task_count < 0:
        raise ValueError(f'task_count: must be >= 0 (0 = all), got {task_count}')
    if task_count:
        tasks = tasks[:task_count]
    if control_rate_hz:
        if not (math.isfinite(control_rate_hz) and 1.0 <= control_rate_hz <= 1000.0):
            raise ValueError(f'control_rate_hz: must be in [1, 1000] Hz (0 = the mission\'s), '
                             f'got {control_rate_hz}')
        tasks = [replace(t, dt=1.0 / control_rate_hz) for t in tasks]
    return tasks


@dataclass
class TaskRecord:
    """What happened on one task: its reconfiguration and its tracking."""

    index: int
    name: str
    kind: str
    steps: int
    dt: float
    old_config: object
    config: object = None
    success: bool = False
    applied: bool = False
    message: str = ''
    info: dict = field(default_factory=dict)  # optimizer answer: fitness, generations, ...
    wall_request: float = math.nan
    wall_answer: float = math.nan
    wall_start: float = math.nan
    t_change: float = math.nan
    t_answer: float = math.nan
    t_applied: float = math.nan
    t_start: float = math.nan
    t_end: float = math.nan
    x0: list = None
    thrust0: list = None
    w0: list = None  # the controller's integral acceleration at the task start
    angle_error: float = math.nan  # rad, largest |measured - target| at the task start
    metrics: TaskMetrics = None

    @property
    def latency(self):
        """Wall s from the optimizer request to its answer."""
        return self.wall_answer - self.wall_request

    def to_dict(self):
        """JSON-ready dict of the record (configurations as ``config_to_dict``)."""
        m = self.metrics
        return {
            'index': self.index, 'name': self.name, 'kind': self.kind, 'steps': self.steps,
            'dt': self.dt, 'success': self.success, 'applied': self.applied,
            'message': self.message, 'old_config': config_to_dict(self.old_config),
            'config': config_to_dict(self.config) if self.config is not None else None,
            'optimizer': self.info, 'latency': _num(self.latency),
            'reconfiguration_wall': _num(self.wall_start - self.wall_request),
            'reconfiguration_sim': _num(self.t_start - self.t_change),
            'optimizer_sim': _num(self.t_answer - self.t_change),
            'servo_sim': _num(self.t_applied - self.t_answer),
            't_change': _num(self.t_change), 't_start': _num(self.t_start),
            't_end': _num(self.t_end), 'x0': self.x0, 'thrust0': self.thrust0, 'w0': self.w0,
            'angle_error_deg': _num(math.degrees(self.angle_error)),
            'steps_done': m.steps if m else 0, 'completed': bool(m and m.steps == self.steps),
            'ise': m.ise if m else None, 'rms': m.rms if m else None,
            'energy': m.energy if m else None, 'max_error': m.max_error if m else None,
        }


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


class MissionSequencer:
    """Task sequence of a mission (see module docstring)."""

    def __init__(self, vehicle, tasks, config, settle_time=3.0, start_tolerance=0.05,
                 settle_timeout=60.0, angle_tolerance=0.0035, settle_speed=0.01,
                 settle_rate=0.01):
        if not tasks:
            raise ValueError('tasks: the mission has no task to run')
        self.vehicle = vehicle
        self.tasks = list(tasks)
        self.config = config  # in effect (or being applied)
        self.settle_time = float(settle_time)
        self.start_tolerance = float(start_tolerance)
        self.settle_timeout = float(settle_timeout)
        self.angle_tolerance = float(angle_tolerance)
        self.settle_speed = float(settle_speed)
        self.settle_rate = float(settle_rate)
        self.records = []
        self.index = -1
        self.phase = 'request'
        self.pending = 0  # parameter changes not yet acknowledged (kept by the node)
        self._refs = None
        self._i = 0
        self._t_settle = 0.0
        self._hold = None
        self._target = None
        self.last_error = 0.0

    # -- queries -------------------------------------------------------------------
    @property
    def task(self):
        """The current task (None before the first step)."""
        return self.tasks[self.index] if 0 <= self.index < len(self.tasks) else None

    @property
    def record(self):
        """The current task's record."""
        return self.records[-1] if self.records else None

    @property
    def state(self):
        """MissionStatus state: waiting, reconfiguring, running or done."""
        if self.index < 0:
            return 'waiting'
        return {'run': 'running', 'done': 'done'}.get(self.phase, 'reconfiguring')

    def task_time(self, t):
        """Sim s since the current task started (0 while reconfiguring)."""
        r = self.record
        return t - r.t_start if r is not None and self.phase == 'run' else 0.0

    # -- driving -------------------------------------------------------------------
    def step(self, t, eta, nu, thrust, azimuth, elevation, wall, integral=None):
        """Account control step at ``t`` s; return (reference of the next step, actions).

        ``integral`` (6,) is the controller's integral acceleration at this step
        when known: it is recorded at a task's start, so the task can be
        re-flown in-process from exactly where the vehicle was.

        The reference is (pose, vel, acc), (6,) each; actions is a list of
        ('request', task) / ('apply', config) / ('started', record) / ('done', None).
        """
        actions = []
        if self.index < 0:
            self._begin(0, t, wall, actions)
        if self.phase != 'run' and self._hold is not None:
            # Holding station (waiting for the optimizer, turning the servos, settling):
            # the status reports the live error against the hold pose.
            e = tracking_error(eta, self.config.tracking_point, self._hold)
            self.last_error = float(np.linalg.norm(e[:3]))
        if self.phase == 'apply':
            reached = self._angle_error(azimuth, elevation) <= self.angle_tolerance
            if reached and self.pending == 0:
                self.record.t_applied = t
                self.phase = 'settle'
                self._t_settle = t
        if self.phase == 'settle':
            held = t - self._t_settle
            nu = np.asarray(nu, dtype=float)
            close = (self.last_error <= self.start_tolerance and abs(e[5]) <= 0.05
                     and np.linalg.norm(nu[:3]) <= self.settle_speed
                     and np.linalg.norm(nu[3:]) <= self.settle_rate)
            if (held >= self.settle_time and close) or held >= self.settle_timeout:
                r = self.record
                r.angle_error = self._angle_error(azimuth, elevation)
                self.phase = 'run'
                self._i = 0
                return self._ref(0), actions
        if self.phase == 'run':
            return self._run(t, eta, nu, thrust, azimuth, elevation, wall, actions, integral)
        return (self._hold, np.zeros(6), np.zeros(6)), actions

    def _run(self, t, eta, nu, thrust, azimuth, elevation, wall, actions, integral=None):
        r = self.record
        i = self._i
        if i == 0:
            r.t_start = t
            r.wall_start = wall
            r.x0 = [float(v) for v in np.r_[eta, nu]]
            r.thrust0 = [float(v) for v in thrust]
            r.w0 = None if integral is None else [float(v) for v in integral]
            r.angle_error = self._angle_error(azimuth, elevation)
            actions.append(('started', r))
        e = tracking_error(eta, self.config.tracking_point, self._refs[0][i])
        self.last_error = float(np.linalg.norm(e[:3]))
        r.metrics.add(e, thrust)
        if i + 1 < r.steps:
            self._i = i + 1
            return self._ref(i + 1), actions
        r.t_end = t + r.dt
        if self.index + 1 < len(self.tasks):
            self._begin(self.index + 1, t, wall, actions)
        else:
            self.phase = 'done'
            self._hold = self.task.end_pose()
            actions.append(('done', None))
        return (self._hold, np.zeros(6), np.zeros(6)), actions

    def _ref(self, i):
        return self._refs[0][i], self._refs[1][i], self._refs[2][i]

    def _begin(self, index, t, wall, actions):
        self.index = index
        task = self.tasks[index]
        self._refs = task.reference()
        self._hold = task.start_pose()
        self.phase = 'request'
        rec = TaskRecord(index=index, name=task.name, kind=task.kind, steps=task.steps,
                         dt=task.dt, old_config=self.config, t_change=t, wall_request=wall,
                         metrics=TaskMetrics(self.vehicle, task.dt))
        self.records.append(rec)
        actions.append(('request', task))

    def answer(self, success, config, message, wall, info=None, t=math.nan):
        """The optimizer's answer (or failure) at sim time ``t``; returns ('apply', config)."""
        if self.phase != 'request':
            return None
        r = self.record
        r.t_answer = t
        r.success = bool(success and config is not None)
        r.message = message
        r.wall_answer = wall
        r.info = dict(info or {})
        if r.success:
            self.config = config
        r.config = self.config
        r.applied = r.success
        t = self.vehicle.thrusters
        self._target = t.clip_angles(self.config.azimuth, self.config.elevation)
        self.phase = 'apply'
        return ('apply', self.config)

    def refused(self, message):
        """A parameter change was refused or timed out: the configuration is not all in effect."""
        r = self.record
        if r is not None:
            r.applied = False
            r.message = f'{r.message}; {message}' if r.message else message

    def _angle_error(self, azimuth, elevation):
        if self._target is None:
            return 0.0
        return float(max(np.max(np.abs(np.asarray(azimuth) - self._target[0])),
                         np.max(np.abs(np.asarray(elevation) - self._target[1]))))
