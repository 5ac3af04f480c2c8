"""The supervisor's mission logic as a plain class (no rclpy): reconfigure, run, repeat.

Driven by the lockstep loop: ``step()`` is called with the measured state of
control step k and returns the reference of step k + 1 (the supervisor
publishes it one step ahead, so the controller never waits for it) plus the
actions the node must carry out (ask the optimizer, apply a configuration).
For each task, in order:

1. The configuration for the task. *Look-ahead*: while task k flies, the
   node asks for task k + 1 (``('lookahead', index)`` when task k starts); when
   task k ends with that answer ready and the vehicle where the answer assumed
   it (tracking point within ``lookahead_tolerance`` of task k + 1's start), it
   is applied at once. Otherwise *hold and ask* (the first task, a late or
   failed look-ahead): ``request`` holds station at the task's start pose and
   asks (the node does the call, or waits for the look-ahead already in
   flight; it reports with ``answer()``, also on failure, timeout or absence).
2. ``apply``: the chosen configuration (or, on failure, the current one) goes
   out as thruster-angle setpoints and controller parameters; wait until the
   parameter changes are acknowledged (``pending`` back to 0) and the measured
   angles are within ``angle_tolerance`` of their targets.
3. ``settle``: hold at least ``settle_time`` s (≥ the controller's blend time)
   and until the new tracking point is within ``start_tolerance`` m of the
   start pose and the vehicle is at rest (|v| ≤ ``settle_speed`` m/s, |ω| ≤
   ``settle_rate`` rad/s) — or ``settle_timeout`` s passed — so the task starts
   as the optimiser's rollout starts it: on the reference, under control, with
   the thrusts at their command.
4. ``run``: the task's reference, step by step; tracking error and energy are
   accumulated with the rollout's definitions (``core.plant.TaskMetrics``).

A thruster fault (``fault()``, from the vehicle's own detection) during a run:
the allocator has already dropped the thruster; the sequencer asks for the
rest of the task over the healthy thrusters (``('reoptimise', task rest)``),
applies the answer live without stopping (``('apply_live', config)``), and
forgets any look-ahead answer computed for the old health. Every decision is a
``Reconfiguration`` in ``events``.

Times are sim seconds unless named ``wall``.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .configuration import config_to_dict
from .faults import ThrusterHealth
from .plant import TaskMetrics, tracking_error
from .tasks import step_problem

PHASES = ('request', 'apply', 'settle', 'run', 'done')
TRIGGERS = ('task_change', 'look_ahead', 'fault')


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
        for t in tasks:
            why = step_problem(t)
            if why:
                raise ValueError(f'control_rate_hz: {control_rate_hz:g} Hz for task {t.name!r} '
                                 f'{why}')
    return tasks


@dataclass
class Reconfiguration:
    """One reconfiguration decision: why, what was asked, what was answered and applied."""

    task_index: int
    task: str
    trigger: str  # one of TRIGGERS
    old_config: object
    config: object = None
    success: bool = False
    applied: bool = False
    message: str = ''
    info: dict = field(default_factory=dict)  # optimizer answer: fitness, generations, ...
    t_trigger: float = math.nan  # the task change or the fault, sim s
    t_request: float = math.nan
    t_answer: float = math.nan
    t_applied: float = math.nan  # servos reached, parameters acknowledged
    t_flying: float = math.nan  # the configuration flies its task (task start, or applied)
    wall_request: float = math.nan
    wall_answer: float = math.nan
    health: object = field(default=None, repr=False, compare=False)  # as known when asked

    @property
    def latency(self):
        """Wall s from the optimizer request to its answer."""
        return self.wall_answer - self.wall_request

    @property
    def interruption(self):
        """Sim s from the trigger (task end or fault) until the configuration flew."""
        return self.t_flying - self.t_trigger

    def to_dict(self):
        """JSON-ready dict."""
        return {'task_index': self.task_index, 'task': self.task, 'trigger': self.trigger,
                'success': self.success, 'applied': self.applied, 'message': self.message,
                'old_config': config_to_dict(self.old_config),
                'config': config_to_dict(self.config) if self.config is not None else None,
                'optimizer': self.info, 'latency': _num(self.latency),
                'interruption_sim': _num(self.interruption),
                't_trigger': _num(self.t_trigger), 't_request': _num(self.t_request),
                't_answer': _num(self.t_answer), 't_applied': _num(self.t_applied),
                't_flying': _num(self.t_flying)}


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
    trigger: str = 'task_change'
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
    faults: list = field(default_factory=list)  # sim times and descriptions of faults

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
            'trigger': self.trigger, 'message': self.message,
            'old_config': config_to_dict(self.old_config),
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
            'faults': self.faults,
        }


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


class MissionSequencer:
    """Task sequence of a mission (see module docstring)."""

    def __init__(self, vehicle, tasks, config, settle_time=3.0, start_tolerance=0.05,
                 settle_timeout=60.0, angle_tolerance=0.0035, settle_speed=0.01,
                 settle_rate=0.01, lookahead=True, lookahead_tolerance=0.5):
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
        self.lookahead = bool(lookahead)
        self.lookahead_tolerance = float(lookahead_tolerance)
        self.health = ThrusterHealth.healthy(vehicle.thrusters.n)
        self.records = []
        self.events = []  # Reconfiguration, in order
        self.index = -1
        self.phase = 'request'
        self.pending = 0  # parameter changes not yet acknowledged (kept by the node)
        self._ahead = {}  # task index -> ready look-ahead answer (config, info, message, wall)
        self._live = None  # Reconfiguration being applied live (fault), or None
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
    def event(self):
        """The latest reconfiguration decision."""
        return self.events[-1] if self.events else None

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

    def remaining(self, t):
        """Sim s left of the current task's run (0 unless running)."""
        r = self.record
        if r is None or self.phase != 'run':
            return 0.0
        return max(0.0, r.t_start + r.steps * r.dt - t)

    # -- driving -------------------------------------------------------------------
    def step(self, t, eta, nu, thrust, azimuth, elevation, wall, integral=None):
        """Account control step at ``t`` s; return (reference of the next step, actions).

        ``integral`` (6,) is the controller's integral acceleration at this step
        when known: it is recorded at a task's start, so the task can be
        re-flown in-process from exactly where the vehicle was.

        The reference is (pose, vel, acc), (6,) each; actions is a list of
        ('request', task), ('lookahead', task index), ('apply', config),
        ('apply_live', config), ('started', record), ('done', None).
        """
        actions = []
        if self.index < 0:
            self._begin(0, t, wall, actions, eta)
        e = None
        if self.phase != 'run' and self._hold is not None:
            # Holding station (waiting for the optimizer, turning the servos, settling):
            # the status reports the live error against the hold pose.
            e = tracking_error(eta, self.config.tracking_point, self._hold)
            self.last_error = float(np.linalg.norm(e[:3]))
        if self.phase == 'apply':
            reached = self._angle_error(azimuth, elevation) <= self.angle_tolerance
            if reached and self.pending == 0:
                self.record.t_applied = t
                self.event.t_applied = t
                self.phase = 'settle'
                self._t_settle = t
        if self.phase == 'settle':
            held = t - self._t_settle
            nu = np.asarray(nu, dtype=float)
            close = (self.last_error <= self.start_tolerance and abs(e[5]) <= 0.05
                     and np.linalg.norm(nu[:3]) <= self.settle_speed
                     and np.linalg.norm(nu[3:]) <= self.settle_rate)
            if (held >= self.settle_time and close) or held >= self.settle_timeout:
                self.phase = 'run'
                self._i = 0
        if self.phase == 'run':
            if self._live is not None and np.isnan(self._live.t_applied) and self.pending == 0 \
                    and self._angle_error(azimuth, elevation) <= self.angle_tolerance:
                self._live.t_applied = t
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
            self.event.t_flying = t
            actions.append(('started', r))
            if self.lookahead and self.index + 1 < len(self.tasks):
                actions.append(('lookahead', self.index + 1))
        e = tracking_error(eta, self.config.tracking_point, self._refs[0][i])
        self.last_error = float(np.linalg.norm(e[:3]))
        r.metrics.add(e, thrust)
        if i + 1 < r.steps:
            self._i = i + 1
            return self._ref(i + 1), actions
        r.t_end = t + r.dt
        if self._live is not None and np.isnan(self._live.t_applied):
            self._live = None  # the task ended before the live change completed
        if self.index + 1 < len(self.tasks):
            self._begin(self.index + 1, t, wall, actions, eta)
        else:
            self.phase = 'done'
            self._hold = self.task.end_pose()
            actions.append(('done', None))
        return (self._hold, np.zeros(6), np.zeros(6)), actions

    def _ref(self, i):
        return self._refs[0][i], self._refs[1][i], self._refs[2][i]

    def _begin(self, index, t, wall, actions, eta):
        self.index = index
        task = self.tasks[index]
        self._refs = task.reference()
        self._hold = task.start_pose()
        self._live = None
        rec = TaskRecord(index=index, name=task.name, kind=task.kind, steps=task.steps,
                         dt=task.dt, old_config=self.config, t_change=t, wall_request=wall,
                         metrics=TaskMetrics(self.vehicle, task.dt))
        self.records.append(rec)
        ready = self._ahead.pop(index, None)
        if ready is not None:
            gap = tracking_error(eta, ready[0].tracking_point, self._hold)
            if float(np.linalg.norm(gap[:3])) <= self.lookahead_tolerance:
                config, info, message, wall_answer, ev = ready
                ev.t_trigger = t
                self.events.append(ev)
                rec.trigger = 'look_ahead'
                rec.wall_request, rec.wall_answer = ev.wall_request, wall_answer
                self._accept(rec, ev, True, config, message, info, t)
                actions.append(('apply', self.config))
                return
        self.phase = 'request'
        self.events.append(Reconfiguration(index, task.name, 'task_change', self.config,
                                           t_trigger=t, t_request=t, wall_request=wall))
        actions.append(('request', task))

    def _accept(self, rec, ev, success, config, message, info, t):
        """Take an answer for the current task at ``t``: apply it (or keep the configuration)."""
        rec.t_answer = t
        if math.isnan(ev.t_answer):
            ev.t_answer = t
        ok = bool(success and config is not None)
        rec.success = ev.success = ok
        rec.message = ev.message = message
        rec.info = ev.info = dict(info or {})
        if ok:
            self.config = config
        rec.config = ev.config = self.config
        rec.applied = ev.applied = ok
        t_ = self.vehicle.thrusters
        self._target = t_.clip_angles(self.config.azimuth, self.config.elevation)
        self.phase = 'apply'

    def answer(self, success, config, message, wall, info=None, t=math.nan):
        """The optimizer's answer (or failure) for the held task; returns ('apply', config)."""
        if self.phase != 'request':
            return None
        r = self.record
        ev = self.event
        r.wall_answer = ev.wall_answer = wall
        ev.t_answer = t
        self._accept(r, ev, success, config, message, info, t)
        return ('apply', self.config)

    def lookahead_request(self, index, t, wall):
        """The node sent the look-ahead request for task ``index`` at ``t``."""
        return Reconfiguration(index, self.tasks[index].name, 'look_ahead', self.config,
                               t_request=t, wall_request=wall, health=self.health)

    def lookahead_answer(self, index, ev, success, config, message, wall, info=None,
                         t=math.nan):
        """A look-ahead answer for task ``index`` (requested as ``ev``); returns an action or None.

        Kept for the task change when it succeeded and the health has not changed
        since; when the task is already being held for (it arrived late), it is
        that task's answer. An answer computed for another thruster health is
        dropped; if its task is being held for, ('reask', task) asks again.
        """
        ev.t_answer, ev.wall_answer = t, wall
        if ev.health is not None and ev.health is not self.health:
            ev.success = False
            ev.message = f'dropped (computed before the thruster health changed): {message}'
            if index == self.index and self.phase == 'request':
                return ('reask', self.task)
            return None
        if index == self.index and self.phase == 'request':
            self.events[-1] = replace(ev, trigger='look_ahead', t_trigger=self.event.t_trigger)
            self.record.trigger = 'look_ahead'
            self.record.wall_request = ev.wall_request
            return self.answer(success, config, message, wall, info, t)
        if success and config is not None and index > self.index:
            ev.config, ev.info, ev.message = config, dict(info or {}), message
            self._ahead[index] = (config, info, message, wall, ev)
        return None

    def drop_lookahead(self):
        """Forget look-ahead answers (their health or start no longer holds)."""
        self._ahead.clear()

    def fault(self, health, t, description=''):
        """The vehicle declared a thruster fault: returns ('reoptimise', rest of task) or None."""
        self.health = health
        self.drop_lookahead()
        r = self.record
        if r is not None:
            r.faults.append({'t': float(t), 'fault': description})
        if self.phase != 'run' or r is None:
            return None
        t_task = t - r.t_start
        return ('reoptimise', self.task, t_task)

    def fault_request(self, t, wall):
        """The node sent the re-optimisation request at ``t``; the decision is recorded."""
        ev = Reconfiguration(self.index, self.task.name, 'fault', self.config, t_trigger=t,
                             t_request=t, wall_request=wall)
        self.events.append(ev)
        return ev

    def fault_answer(self, ev, success, config, message, wall, info=None, t=math.nan):
        """The re-optimisation's answer: ('apply_live', config) while the task still runs."""
        ev.t_answer, ev.wall_answer = t, wall
        ev.message, ev.info = message, dict(info or {})
        ev.success = bool(success and config is not None)
        ev.config = config if ev.success else self.config
        if not ev.success or self.phase != 'run' or ev.task_index != self.index:
            return None
        self.config = config
        ev.applied = True
        ev.t_flying = t
        self._live = ev
        self._target = self.vehicle.thrusters.clip_angles(config.azimuth, config.elevation)
        self.record.config = config
        return ('apply_live', config)

    def refused(self, message):
        """A parameter change was refused or timed out: the configuration is not all in effect."""
        r = self.record
        if r is not None:
            r.applied = False
            r.message = f'{r.message}; {message}' if r.message else message
        if self.event is not None:
            self.event.applied = False

    def _angle_error(self, azimuth, elevation):
        if self._target is None:
            return 0.0
        free = ~self.health.stuck
        err = np.maximum(np.abs(np.asarray(azimuth) - self._target[0]),
                         np.abs(np.asarray(elevation) - self._target[1]))
        return float(np.max(err[free])) if np.any(free) else 0.0
