"""The mission policy: every decision of a mission, one pure state machine (no ROS, no I/O).

Plan before departure, refine live, never worse than the plan. The policy flies
a mission's plan (``core.plan``) task by task, driven by events, and answers
each with typed actions the supervisor node (or the in-process fault study)
carries out:

events                                   actions
------                                   -------
``step(Observation)``, every control     ``Apply`` a configuration (servo setpoints and
step: the reference of the next step      one blended controller change); ``SetCurrent``
``answered(request, Answer)``             (the task's current for the plant, and the
``failed(request, why)``                  estimate the configuration was scored with, for
``fault(health, t, what)``                the controller); ``Ask`` the optimizer; ``Cancel``
``optimizer_back(wall)``                  its search; ``Started``; ``Finished`` (the
``parameters_done(ok, message)``          verdict); ``Note`` (a line for the log)

For each task, in order:

1. **apply**: at the task change the configuration it flies is applied at once
   — the plan's, or a live refinement ready for it that beat the plan on the
   same plants, or the plan's contingency when a thruster has failed. Nothing
   waits for a search. The phase ends when the servos reach the new angles and
   the controller acknowledged its change.
2. **settle**: hold at the task's start at least ``settle_time`` s until the
   tracking point is within ``start_tolerance`` m and the vehicle at rest (or
   ``settle_timeout`` s passed), so the task starts as every scored rollout
   starts it.
3. **run**: the task's reference step by step; tracking error and energy are
   accumulated with the rollout's definitions. At its first step the policy
   asks for a refinement of the next task (``lookahead``): the plan's
   configuration as the search's seed and baseline, the next task's start at
   rest, the current the vehicle has seen (``estimation.CurrentEstimator``,
   else the plan's), a deadline that fits in what is left of this task at the
   measured real-time factor. The answer carries the baseline's and the
   refinement's objectives on the same plants; the refinement is kept for the
   next task only when it is lower.

A thruster fault (the vehicle's own detection): the plan's contingency for that
thruster and task is applied at the next control step (``Apply`` with
``live``), in any phase; a refinement of the rest of the task is asked for from
it, and applied live when it beats the contingency; answers computed for the
old health are dropped. Later tasks fly their contingencies.

At the end ``Finished`` carries the verdict: ``failed`` when the tracking error
passed ``abort_error`` or a task's RMS passed ``max_task_rms``; ``degraded``
when a task flew above its tolerance, or above ``degrade_factor`` times the
test-set worst case of the configuration it flew; else ``complete``.

Times are sim seconds unless named ``wall``.
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TypeAlias

import numpy as np

from .configuration import PropulsionConfig, config_to_dict
from .control import tracking_point_pose
from .estimation import CurrentEstimator
from .faults import ThrusterHealth
from .mission import Mission
from .plan import Plan
from .plant import TaskMetrics, tracking_error
from .tasks import Task, Transfer, step_problem
from .vehicle import Vehicle

PHASES = ('apply', 'settle', 'run', 'done')
SOURCES = ('plan', 'refined', 'contingency', 'current')
VERDICTS = ('complete', 'degraded', 'failed')
FINAL_STATES = VERDICTS + ('aborted',)  # a mission status in one of these: the mission is over
EXIT_STATUS = {'complete': 0, 'failed': 1, 'degraded': 3}  # 2: refused to start (bad input)
SMOOTHING = 0.25  # s, time constant of the velocity the settle check reads
REST = 1e-3  # m/s, rad/s: a reference slower than this in every DOF is at rest


def mission_tasks(mission: Mission, control_rate_hz: float = 0.0,
                  task_count: int = 0) -> list[Task]:
    """The mission's tasks, optionally at another control rate and only the first ``task_count``.

    The bring-up, the supervisor and the tests all build the task list here, so
    the distributed run and the in-process comparison simulate the same tasks.
    """
    tasks = list(mission.tasks)
    if task_count < 0:
        raise ValueError(f'task_count: must be >= 0 (0 = all), got {task_count}')
    if task_count > len(tasks):
        raise ValueError(f'task_count: the mission {mission.name!r} has {len(tasks)} tasks, '
                         f'got {task_count}')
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


# -- events and actions ----------------------------------------------------------------


@dataclass(frozen=True)
class Observation:
    """One control step as the vehicle measured it."""

    t: float  # sim s
    eta: np.ndarray  # (6,)
    nu: np.ndarray  # (6,)
    thrust: np.ndarray  # (N,) N
    azimuth: np.ndarray  # (N,) rad, measured
    elevation: np.ndarray  # (N,) rad, measured
    wall: float = math.nan  # monotonic wall s
    rtf: float = 1.0  # measured real-time factor
    integral: np.ndarray | None = None  # (6,) the controller's integral acceleration, if known


@dataclass(frozen=True)
class Request:
    """A search the policy wants: the optimizer's Reconfigure request, core side."""

    id: int
    kind: str  # 'lookahead' (the next task) or 'fault' (the rest of the task flying)
    task_index: int
    task: Task  # at the flight rate (its current: the estimate)
    baseline: PropulsionConfig  # the answer must beat it: seed and baseline
    health: ThrusterHealth
    deadline: float  # wall s
    search_rate_hz: float
    x0: np.ndarray | None = None  # (12,) or None: on the task's reference at rest
    wall: float = math.nan  # when the policy asked for it
    # Keep the baseline's tracking point: a refinement then moves the vehicle at a task
    # change no further than the plan does, and one applied in flight not at all.
    hold_tracking_point: bool = True


@dataclass(frozen=True)
class Answer:
    """The optimizer's answer to a Request (``score``: objectives on the request's plants)."""

    success: bool
    config: PropulsionConfig | None = None  # the refinement (or the baseline when nothing beat it)
    message: str = ''
    baseline_score: float = math.nan
    refined_score: float = math.nan
    info: dict = field(default_factory=dict)  # generations, evaluations, ensembles, ...


@dataclass(frozen=True)
class Apply:
    """Send ``config``: servo setpoints and one blended controller change."""

    config: PropulsionConfig
    source: str  # one of SOURCES
    task: str
    live: bool = False  # during a task's run (a fault) rather than at a task change
    why: str = ''


@dataclass(frozen=True)
class SetCurrent:
    """The task's current: ``planned`` for the plant, ``estimate`` for the controller."""

    task: str
    planned: tuple
    estimate: tuple


@dataclass(frozen=True)
class Ask:
    """Send ``request`` to the optimizer (one at a time)."""

    request: Request


@dataclass(frozen=True)
class Cancel:
    """Stop the search of ``request`` (it answers with its best so far)."""

    request: Request
    why: str = ''


@dataclass(frozen=True)
class Started:
    """Task ``record`` starts flying at this step."""

    record: 'TaskRecord'


@dataclass(frozen=True)
class Finished:
    """The mission ended: ``verdict`` one of VERDICTS, ``reasons`` one line each."""

    verdict: str
    message: str
    reasons: tuple = ()

    @property
    def exit_status(self) -> int:
        """The supervisor's exit status for this verdict (EXIT_STATUS)."""
        return EXIT_STATUS[self.verdict]


@dataclass(frozen=True)
class Note:
    """A line for the log: ``level`` 'info', 'warn' or 'error'."""

    level: str
    text: str


# What the policy answers an event with.
Action: TypeAlias = Apply | SetCurrent | Ask | Cancel | Started | Finished | Note


# -- records -------------------------------------------------------------------------


@dataclass
class Reconfiguration:
    """One decision: a configuration chosen for a task, why, and how it compared."""

    task_index: int
    task: str
    trigger: str  # 'task_change', 'look_ahead' (a refinement asked ahead) or 'fault'
    old_config: PropulsionConfig
    config: PropulsionConfig | None = None
    source: str = 'plan'  # one of SOURCES: what flies
    success: bool = True
    applied: bool = False
    message: str = ''
    baseline_score: float = math.nan  # the plan's (or contingency's) objective, same plants
    refined_score: float = math.nan
    info: dict = field(default_factory=dict)
    t_trigger: float = math.nan
    t_request: float = math.nan
    t_answer: float = math.nan
    t_applied: float = math.nan
    t_flying: float = math.nan
    wall_request: float = math.nan
    wall_answer: float = math.nan
    steps_to_apply: int = -1  # control steps from a fault's detection to its Apply

    @property
    def latency(self) -> float:
        """Wall s from the request to its answer."""
        return self.wall_answer - self.wall_request

    @property
    def interruption(self) -> float:
        """Sim s from the trigger (task end or fault) until the configuration flew."""
        return self.t_flying - self.t_trigger

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {'task_index': self.task_index, 'task': self.task, 'trigger': self.trigger,
                'source': self.source, 'success': self.success, 'applied': self.applied,
                'message': self.message,
                'old_config': config_to_dict(self.old_config),
                'config': config_to_dict(self.config) if self.config is not None else None,
                'baseline_score': _num(self.baseline_score),
                'refined_score': _num(self.refined_score), 'optimizer': self.info,
                'latency': _num(self.latency), 'interruption_sim': _num(self.interruption),
                't_trigger': _num(self.t_trigger), 't_request': _num(self.t_request),
                't_answer': _num(self.t_answer), 't_applied': _num(self.t_applied),
                't_flying': _num(self.t_flying), 'steps_to_apply': self.steps_to_apply}


@dataclass
class TaskRecord:
    """What happened on one task: which configuration flew, from where, and its tracking."""

    index: int
    name: str
    kind: str
    steps: int
    dt: float
    old_config: PropulsionConfig
    config: PropulsionConfig | None = None
    source: str = 'plan'
    applied: bool = True
    message: str = ''
    tolerance: float = math.nan  # m
    reference_worst: float = math.nan  # m, test-set worst RMS of the entry that flew
    plan_score: float = math.nan  # the plan's objective on a refinement's plants
    refined_score: float = math.nan
    current: tuple = (0.0, 0.0, 0.0)  # the controller's estimate it flew with
    t_change: float = math.nan
    t_applied: float = math.nan
    t_start: float = math.nan
    t_end: float = math.nan
    wall_start: float = math.nan
    x0: list[float] | None = None
    thrust0: list[float] | None = None
    w0: list[float] | None = None  # the controller's integral acceleration at the task start
    angle_error: float = math.nan  # rad, largest |measured - target| at the task start
    metrics: TaskMetrics | None = None
    faults: list = field(default_factory=list)
    configs: list = field(default_factory=list)  # (t, source, name): every change in flight

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the record."""
        m = self.metrics
        return {
            'index': self.index, 'name': self.name, 'kind': self.kind, 'steps': self.steps,
            'dt': self.dt, 'source': self.source, 'applied': self.applied,
            'message': self.message,
            'old_config': config_to_dict(self.old_config),
            'config': config_to_dict(self.config) if self.config is not None else None,
            'tolerance': _num(self.tolerance), 'reference_worst_rms': _num(self.reference_worst),
            'plan_score': _num(self.plan_score), 'refined_score': _num(self.refined_score),
            'current': [float(v) for v in self.current],
            'reconfiguration_sim': _num(self.t_start - self.t_change),
            'servo_sim': _num(self.t_applied - self.t_change),
            't_change': _num(self.t_change), 't_start': _num(self.t_start),
            't_end': _num(self.t_end), 'x0': self.x0, 'thrust0': self.thrust0, 'w0': self.w0,
            'angle_error_deg': _num(math.degrees(self.angle_error)),
            'steps_done': m.steps if m else 0, 'completed': bool(m and m.steps == self.steps),
            'ise': m.ise if m else None, 'rms': m.rms if m else None,
            'energy': m.energy if m else None, 'max_error': m.max_error if m else None,
            'faults': self.faults,
            'configurations': [{'t': t, 'source': s, 'name': n} for t, s, n in self.configs],
        }


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


@dataclass
class PolicySettings:
    """The policy's thresholds (sim s, m, m/s, rad/s, rad; wall s where named)."""

    settle_time: float = 1.5
    start_tolerance: float = 0.05
    settle_timeout: float = 30.0
    settle_speed: float = 0.02  # of the velocity low-passed over SMOOTHING s
    settle_rate: float = 0.02  # yaw rate, low-passed too
    angle_tolerance: float = 0.0087  # rad (0.5 deg)
    transfer_accel: float = 0.1  # m/s^2 (and rad/s^2): the peak of a transfer between tasks
    lookahead: bool = True  # refine the next task while one flies
    lookahead_tolerance: float = 0.5  # m: a refinement flies only from where it assumed
    lookahead_margin: float = 0.7  # share of the wall time left a search may take
    max_deadline: float = 30.0  # wall s a search may take at most
    # Sim s per wall s the loop runs at most (the simulator's pace; 0 or inf: unknown).
    # A search's deadline assumes the loop may run this fast, not only as fast as measured:
    # a pace measured while the loop was slow would give a deadline the task outruns.
    real_time_factor: float = 0.0
    min_deadline: float = 0.5  # wall s: less is not worth asking
    abort_error: float = 20.0
    max_task_rms: float = 0.5
    degrade_factor: float = 2.0  # x the test-set worst RMS of what flew
    stuck_tolerance: float = 0.0175  # rad: a servo stuck this close to the plan is 'at' it


class MissionPolicy:
    """The mission's decisions (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
    tasks : list of Task
        At the flight rate (``mission_tasks``).
    plan : core.plan.Plan
        Checked against the mission already (``plan.load_plan``).
    settings : PolicySettings
    initial : PropulsionConfig
        What flies before the first task's configuration is applied.
    tolerances : dict
        Task name -> tracking RMS tolerance, m.
    search_rate_hz : float
        The rate a refinement searches at (the mission's ``search_rate_hz``).
    """

    def __init__(self, vehicle: Vehicle, tasks: Sequence[Task], plan: Plan,
                 settings: PolicySettings | None = None,
                 initial: PropulsionConfig | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 search_rate_hz: float = 20.0):
        if not tasks:
            raise ValueError('tasks: the mission has no task to run')
        self.vehicle = vehicle
        self.tasks = list(tasks)
        self.plan = plan
        self.s = settings or PolicySettings()
        self.config = initial or vehicle.baseline_configuration
        self.tolerances = dict(tolerances or {})
        self.search_rate_hz = float(search_rate_hz)
        self.health = ThrusterHealth.healthy(vehicle.thrusters.n)
        self.estimator = CurrentEstimator(vehicle)
        self.records: list[TaskRecord] = []
        self.events: list[Reconfiguration] = []
        self.index = -1
        self.phase = 'apply'
        self.pending = 0  # parameter changes not yet acknowledged (the node counts them)
        self.last_error = 0.0
        self.verdict: Finished | None = None
        self.t = 0.0
        self._refs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # task.reference()
        self._i = 0
        self._hold: np.ndarray | None = None
        self._transfer: Transfer | None = None  # tasks.Transfer of the phases before a task's run
        self._eta = np.zeros(6)  # the last measured pose
        self._nu_smooth = np.zeros(6)  # the measured velocity, low-passed
        self._target: tuple[np.ndarray, np.ndarray] | None = None  # clipped angles
        self._t_settle = 0.0
        # task index -> (Answer, Request, Reconfiguration): refinements kept
        self._ready: dict[int, tuple[Answer, Request, Reconfiguration]] = {}
        # task index -> (plan's, refinement's objective) of its answer
        self._scores: dict[int, tuple[float, float]] = {}
        self._wanted: dict[str, Request] = {}  # kind -> Request not sent yet
        self._inflight: Request | None = None  # Request the optimizer works on
        self._ids = 0
        self._cancelled: set[int] = set()  # ids of requests whose search was told to stop
        self._rtf = 1.0
        self._step = 0  # control steps seen
        self._source = 'plan'

    # -- queries -----------------------------------------------------------------------
    @property
    def task(self) -> Task | None:
        """The current task (None before the first step)."""
        return self.tasks[self.index] if 0 <= self.index < len(self.tasks) else None

    @property
    def record(self) -> TaskRecord | None:
        """The current task's record."""
        return self.records[-1] if self.records else None

    @property
    def state(self) -> str:
        """MissionStatus state: waiting, reconfiguring, running, or the verdict."""
        if self.verdict is not None:
            return self.verdict.verdict
        if self.index < 0:
            return 'waiting'
        return 'running' if self.phase == 'run' else 'reconfiguring'

    @property
    def inflight(self) -> Request | None:
        """The Request the optimizer works on, or None."""
        return self._inflight

    def task_time(self, t: float) -> float:
        """Sim s since the current task started (0 while reconfiguring)."""
        r = self.record
        return t - r.t_start if r is not None and self.phase == 'run' else 0.0

    def remaining(self, t: float) -> float:
        """Sim s left of the current task's run (0 unless running)."""
        r = self.record
        if r is None or self.phase != 'run':
            return 0.0
        return max(0.0, r.t_start + r.steps * r.dt - t)

    def pace(self) -> float:
        """Sim s per wall s to plan a search's deadline with: the fastest the loop may run.

        The measured real-time factor, or the simulator's pace
        (``PolicySettings.real_time_factor``) when that is known and faster.
        """
        bound = self.s.real_time_factor
        if bound > 0 and math.isfinite(bound):
            return max(self._rtf, bound)
        return self._rtf

    def deadline_for(self, sim_seconds: float) -> float:
        """Wall s a search may take when its answer is needed in ``sim_seconds``."""
        wall = self.s.lookahead_margin * sim_seconds / max(self.pace(), 1e-3)
        return min(wall, self.s.max_deadline)

    # -- the plan ------------------------------------------------------------------------
    def _planned(self, index):
        """(config, source, Entry or None) a task flies given the health known now."""
        name = self.tasks[index].name
        h = self.health
        faulty = np.flatnonzero((h.efficiency < 1.0) | h.stuck)
        entry = self.plan.entry(name)
        if faulty.size == 0:
            return entry.config, 'plan', entry
        if faulty.size == 1:
            i = int(faulty[0])
            thr = self.vehicle.thrusters.names[i]
            if h.efficiency[i] == 0.0:
                e = self.plan.entry(name, thr, 'dead')
                return e.config, 'contingency', e
            if h.stuck[i]:
                az, el = self.vehicle.thrusters.clip_angles(entry.config.azimuth,
                                                            entry.config.elevation)
                off = max(abs(h.azimuth[i] - az[i]), abs(h.elevation[i] - el[i]))
                if off <= self.s.stuck_tolerance:
                    e = self.plan.entry(name, thr, 'stuck')
                    return e.config, 'contingency', e
        # Weak thrusters (the allocator knows their efficiency), a servo stuck away from
        # the plan, several faults: no planned answer; the plan's angles for the others,
        # and a live refinement from there.
        return entry.config, 'plan', None

    def _reference_worst(self, entry):
        if entry is None or not entry.test:
            return math.nan
        return float(entry.test.get('test_worst_rms', math.nan))

    # -- driving -------------------------------------------------------------------------
    def step(self, obs: Observation) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray],
                                              list[Action]]:
        """Account control step ``obs``; return (reference of the next step, actions).

        The reference is (pose, vel, acc), (6,) each.
        """
        actions: list[Action] = []
        self._step += 1
        dt = obs.t - self.t if self._step > 1 else 0.0
        self.t = obs.t
        self._eta = np.asarray(obs.eta, dtype=float)
        # "At rest" is judged on the velocity low-passed over SMOOTHING s: the odometry's
        # sensor noise alone (1 cm/s) would keep a vehicle at rest from ever being so.
        a = 1.0 - math.exp(-max(dt, 0.0) / SMOOTHING)
        self._nu_smooth += a * (np.asarray(obs.nu, dtype=float) - self._nu_smooth)
        self._rtf = obs.rtf if obs.rtf and math.isfinite(obs.rtf) and obs.rtf > 0 else 1.0
        if self.verdict is not None:
            return (self._hold if self._hold is not None else np.zeros(6), np.zeros(6),
                    np.zeros(6)), actions
        if self.index < 0:
            self._begin(0, obs, actions)
        # A task has begun (``_begin``): its record and its transfer are set.
        assert self._transfer is not None and self.record is not None and self.task is not None
        e = None
        if self.phase != 'run':
            e = tracking_error(obs.eta, self.config.tracking_point,
                               self._transfer.at(obs.t)[0])
            self.last_error = float(np.linalg.norm(e[:3]))
        if self.phase == 'apply' and self.pending == 0 \
                and self._angle_error(obs.azimuth, obs.elevation) <= self.s.angle_tolerance:
            self.record.t_applied = obs.t
            self.phase = 'settle'
        if self.phase == 'settle':
            # Held since the configuration was applied: the servos, the controller's blend
            # and the transfer to the start run at once.
            held = obs.t - self._t_settle
            nu = self._nu_smooth
            assert e is not None  # set above: the phase was 'apply' or 'settle' there
            # Roll and pitch are not tracked (the restoring moment holds them; a servo slew
            # rocks the RSM's pendulum for seconds): at rest is the speed and the yaw rate.
            close = (self.last_error <= self.s.start_tolerance and abs(e[5]) <= 0.05
                     and np.linalg.norm(nu[:3]) <= self.s.settle_speed
                     and abs(nu[5]) <= self.s.settle_rate)
            due = max(self.s.settle_time, self._transfer.end - self._t_settle)
            if (held >= due and close) or held >= self.s.settle_timeout:
                if not close:
                    actions.append(Note('warn', f'{self.task.name}: not settled after '
                                        f'{self.s.settle_timeout:g} s (error '
                                        f'{self.last_error:.3f} m): starting anyway'))
                self.phase = 'run'
                self._i = 0
        if self.phase == 'run':
            ref = self._run(obs, actions)
        else:
            ref = self._transfer.at(obs.t + self.tasks[self.index].dt)
        if self.last_error > self.s.abort_error and self.verdict is None:
            self._finish('failed', f'aborted: tracking error {self.last_error:.2f} m exceeds '
                         f'abort_error {self.s.abort_error:g} m', actions)
        return ref, actions

    def _run(self, obs, actions):
        r = self.record
        i = self._i
        if i == 0:
            r.t_start, r.wall_start = obs.t, obs.wall
            r.x0 = [float(v) for v in np.r_[obs.eta, obs.nu]]
            r.thrust0 = [float(v) for v in obs.thrust]
            r.w0 = None if obs.integral is None else [float(v) for v in obs.integral]
            r.angle_error = self._angle_error(obs.azimuth, obs.elevation)
            ev = self._event()
            if ev is not None and math.isnan(ev.t_flying):
                ev.t_flying = obs.t
            self.estimator.start_task(self.tasks[self.index].current)
            actions.append(Started(r))
            if self.s.lookahead and self.index + 1 < len(self.tasks):
                self._want_lookahead(self.index + 1, obs.wall, actions)
        e = tracking_error(obs.eta, self.config.tracking_point, self._refs[0][i])
        self.last_error = float(np.linalg.norm(e[:3]))
        r.metrics.add(e, obs.thrust)
        self.estimator.add(obs.t, obs.eta, obs.nu, obs.thrust, obs.azimuth, obs.elevation,
                           moving=bool(np.any(np.abs(self._refs[1][i]) > REST)))
        if i + 1 < r.steps:
            self._i = i + 1
            return self._refs[0][i + 1], self._refs[1][i + 1], self._refs[2][i + 1]
        r.t_end = obs.t + r.dt
        self.estimator.end_task()
        if r.metrics.rms > self.s.max_task_rms:
            self._finish('failed', f'failed: task {r.name} tracked with RMS '
                         f'{r.metrics.rms:.3f} m, above max_task_rms {self.s.max_task_rms:g} m',
                         actions)
        elif self.index + 1 < len(self.tasks):
            self._begin(self.index + 1, obs, actions)
        else:
            self.phase = 'done'
            self._hold = self.task.end_pose()
            self._transfer = Transfer.between(obs.t, self._hold, self._hold)
            verdict, message, reasons = self._verdict()
            self._finish(verdict, message, actions, reasons)
        return self._hold, np.zeros(6), np.zeros(6)

    def _event(self):
        """The latest decision about the current task, or None."""
        for ev in reversed(self.events):
            if ev.task_index == self.index:
                return ev
        return None

    def _begin(self, index, obs, actions):
        """Task ``index`` is next: choose its configuration and apply it at once."""
        self.index = index
        task = self.tasks[index]
        self._refs = task.reference()
        self._hold = task.start_pose()
        old = self.config
        config, source, entry = self._planned(index)
        # The controller's estimate: the plan's current plus the error the vehicle has seen
        # (what the integral action took up on the tasks flown so far).
        current = tuple(float(v) for v in self.estimator.estimate(task.current))
        ev = Reconfiguration(index, task.name, 'task_change', old, t_trigger=obs.t,
                             wall_request=obs.wall, wall_answer=obs.wall)
        ready = self._ready.pop(index, None)
        # The objectives of the plan and of the refinement asked for this task, on the same
        # plants, whichever flies.
        plan_score, refined_score = self._scores.pop(index, (math.nan, math.nan))
        if ready is not None:
            answer, req, asked = ready
            gap = tracking_error(obs.eta, old.tracking_point, self._hold)  # where it ends
            if float(np.linalg.norm(gap[:3])) <= self.s.lookahead_tolerance:
                config, source = answer.config, 'refined'
                current = tuple(float(v) for v in req.task.current)
                asked.applied = True
                ev.info = dict(asked.info)
                ev.baseline_score, ev.refined_score = plan_score, refined_score
                ev.wall_request, ev.wall_answer = asked.wall_request, asked.wall_answer
                ev.message = (f'the refinement ({answer.refined_score:.4g}) beat the plan '
                              f'({answer.baseline_score:.4g}) on the same plants')
            else:
                actions.append(Note('warn', f'{task.name}: the refinement assumed the vehicle at '
                                    f'its start, it ended {float(np.linalg.norm(gap[:3])):.2f} m '
                                    'away; flying the plan'))
        if source != 'refined':
            ev.message = {'plan': 'the plan\'s configuration',
                          'contingency': 'the plan\'s contingency for the thruster fault'}[source]
        ev.config, ev.source, ev.applied = config, source, True
        self.events.append(ev)
        rec = TaskRecord(index=index, name=task.name, kind=task.kind, steps=task.steps,
                         dt=task.dt, old_config=old, config=config, source=source,
                         tolerance=self.tolerances.get(task.name, math.nan),
                         reference_worst=self._reference_worst(
                             entry if source != 'refined' else self.plan.entry(task.name)),
                         plan_score=plan_score, refined_score=refined_score, current=current,
                         t_change=obs.t, metrics=TaskMetrics(self.vehicle, task.dt))
        rec.configs.append((float(obs.t), source, config.name))
        self.records.append(rec)
        self._source = source
        self._set(config)
        self._move_to_start(obs.t, obs.eta)
        actions.append(SetCurrent(task.name, tuple(float(v) for v in task.current), current))
        actions.append(Apply(config, source, task.name, why=ev.message))

    def _set(self, config):
        self.config = config
        self._target = self.vehicle.thrusters.clip_angles(config.azimuth, config.elevation)

    def _move_to_start(self, t, eta):
        """Phase 'apply': the new configuration's tracking point moves to the task's start."""
        here, _ = tracking_point_pose(np.asarray(eta, dtype=float), np.zeros(6),
                                      np.asarray(self.config.tracking_point, dtype=float))
        self._transfer = Transfer.between(t, here, self._hold, self.s.transfer_accel)
        self._t_settle = t
        self.phase = 'apply'

    # -- refinements ---------------------------------------------------------------------
    def _next_id(self):
        self._ids += 1
        return self._ids

    def _want_lookahead(self, index, wall, actions):
        """Ask for a refinement of task ``index`` from what it would fly now (plan, contingency).

        Its deadline fits in what is left of the task flying; its current is the
        estimate the vehicle has (the plan's until a task has been flown).
        """
        task = self.tasks[index]
        baseline, _, _ = self._planned(index)
        deadline = self.deadline_for(self.remaining(self.t))
        if deadline < self.s.min_deadline:
            return
        estimate = self.estimator.estimate(task.current)
        self._want(Request(self._next_id(), 'lookahead', index,
                           replace(task, current=tuple(float(v) for v in estimate)), baseline,
                           self.health, deadline, self.search_rate_hz, wall=wall), actions)

    def _want(self, req, actions):
        self._wanted[req.kind] = req
        self._dispatch(actions)

    def _dispatch(self, actions):
        """Ask for the most urgent wanted request; cancel a less urgent one in flight."""
        if not self._wanted:
            return
        kind = 'fault' if 'fault' in self._wanted else 'lookahead'
        if self._inflight is not None:
            if kind == 'fault' and self._inflight.kind == 'lookahead':
                self._cancel(self._inflight, 'a thruster fault needs the optimizer', actions)
            return
        req = self._wanted.pop(kind)
        self._inflight = req
        actions.append(Ask(req))

    def _cancel(self, req, why, actions):
        if req.id not in self._cancelled:
            self._cancelled.add(req.id)
            actions.append(Cancel(req, why))

    def answered(self, req: Request, answer: Answer, wall: float = math.nan) -> list[Action]:
        """The optimizer answered ``req``; returns actions."""
        actions: list[Action] = []
        if self._inflight is None or req.id != self._inflight.id:
            return actions  # given up on already
        self._inflight = None
        ev = Reconfiguration(req.task_index, req.task.name,
                             'look_ahead' if req.kind == 'lookahead' else 'fault',
                             req.baseline, t_request=math.nan, t_answer=self.t,
                             wall_request=req.wall, wall_answer=wall,
                             baseline_score=answer.baseline_score,
                             refined_score=answer.refined_score,
                             info={**answer.info, 'deadline': req.deadline},
                             success=answer.success, message=answer.message)
        better = bool(answer.success and answer.config is not None
                      and answer.refined_score < answer.baseline_score)
        stale = req.health is not self.health
        if stale:
            ev.message = f'dropped: computed before the thruster health changed ({answer.message})'
        elif req.kind == 'lookahead':
            if req.task_index <= self.index:
                ev.message = (f'late: {req.task.name} already flies '
                              f'{self.record.source if self.record else "the plan"} '
                              f'({answer.message})')
                r = self.record
                if (answer.success and r is not None and r.index == req.task_index
                        and r.config is req.baseline and math.isnan(r.plan_score)):
                    # It flies what the refinement was asked to beat: both objectives
                    # on the same plants still say how the two compare.
                    r.plan_score, r.refined_score = answer.baseline_score, answer.refined_score
            elif better:
                ev.config, ev.source = answer.config, 'refined'
                self._ready[req.task_index] = (answer, req, ev)
                self._scores[req.task_index] = (answer.baseline_score, answer.refined_score)
                actions.append(Note('info', f'{req.task.name}: the refinement '
                                    f'({answer.refined_score:.4g}) beats the plan '
                                    f'({answer.baseline_score:.4g}) on the same plants: it '
                                    'flies at the task change'))
            else:
                why = answer.message if not answer.success else (
                    f'the refinement ({answer.refined_score:.4g}) does not beat the plan '
                    f'({answer.baseline_score:.4g})')
                ev.message = f'keeping the plan: {why}'
                actions.append(Note('info', f'{req.task.name}: {ev.message}'))
                if answer.success:
                    self._scores[req.task_index] = (answer.baseline_score,
                                                    answer.refined_score)
        else:  # fault: the rest of the task flying
            if req.task_index != self.index or self.phase != 'run':
                ev.message = f'late: the task is over ({answer.message})'
            elif better:
                # better: a config came back; the task of the request runs: its record is set
                assert answer.config is not None and self.record is not None
                ev.config, ev.source, ev.applied = answer.config, 'refined', True
                ev.t_applied = ev.t_flying = self.t
                self._set(answer.config)
                self.record.configs.append((float(self.t), 'refined', answer.config.name))
                self.record.config, self.record.source = answer.config, 'refined'
                actions.append(Apply(answer.config, 'refined', req.task.name, live=True,
                                     why=f'the refinement ({answer.refined_score:.4g}) beats '
                                     f'the contingency ({answer.baseline_score:.4g})'))
            else:
                ev.message = f'keeping the contingency: {answer.message}'
            if self.s.lookahead and self.index + 1 < len(self.tasks) and not stale:
                self._want_lookahead(self.index + 1, wall, actions)
        self.events.append(ev)
        self._dispatch(actions)
        return actions

    def failed(self, req: Request, why: str, wall: float = math.nan) -> list[Action]:
        """``req`` got no answer (optimizer absent, refused, dead, timed out); returns actions."""
        actions: list[Action] = []
        if self._inflight is not None and req.id == self._inflight.id:
            self._inflight = None
        if self._wanted.get(req.kind) is req:
            del self._wanted[req.kind]
        self.events.append(Reconfiguration(
            req.task_index, req.task.name, 'look_ahead' if req.kind == 'lookahead' else 'fault',
            req.baseline, success=False, message=f'no refinement ({why}): flying the '
            + ('plan' if req.kind == 'lookahead' else 'contingency'), t_answer=self.t,
            wall_request=req.wall, wall_answer=wall))
        actions.append(Note('warn', f'{req.task.name}: no refinement ({why}); flying the '
                            + ('plan' if req.kind == 'lookahead' else 'contingency')))
        self._dispatch(actions)
        return actions

    def resend(self, wall: float) -> list[Action]:
        """The optimizer came back (a new server): the request in flight, with what is left.

        Returns actions: ``Ask`` of the same search with the deadline that is left
        (nothing when none is left).
        """
        req = self._inflight
        if req is None:
            return []
        left = req.deadline - (wall - req.wall) if math.isfinite(req.wall) else req.deadline
        self._inflight = None
        if left < self.s.min_deadline:
            return self.failed(req, 'the optimizer restarted with too little time left', wall)
        again = replace(req, id=self._next_id(), deadline=left, wall=wall)
        self._inflight = again
        return [Ask(again), Note('warn', f'{req.task.name}: the optimizer restarted; asking '
                                 f'it again with the {left:.1f} s left')]

    # -- faults --------------------------------------------------------------------------
    def fault(self, health: ThrusterHealth, t: float, what: str = '',
              steps_since_detection: int = 0) -> list[Action]:
        """The vehicle declared a thruster fault (``health`` as now known); returns actions.

        The contingency is applied at once, in any phase; a refinement of the rest
        of the task is asked for while the task runs.
        """
        actions: list[Action] = []
        self.health = health
        r = self.record
        if r is not None:
            r.faults.append({'t': float(t), 'fault': what})
        self._ready.clear()  # computed for the old health
        self._scores.clear()
        self._wanted.clear()
        if self._inflight is not None:
            self._cancel(self._inflight, 'computed for the old thruster health', actions)
        if self.index < 0 or self.verdict is not None:
            return actions
        assert r is not None and self.task is not None  # a task has begun (``_begin``)
        config, source, entry = self._planned(self.index)
        ev = Reconfiguration(self.index, self.task.name, 'fault', self.config, config=config,
                             source=source, applied=True, t_trigger=t, t_applied=t,
                             t_flying=t, steps_to_apply=int(steps_since_detection),
                             message=(f'{what}: the plan\'s contingency' if source ==
                                      'contingency' else f'{what}: no contingency planned for '
                                      'this fault; the plan\'s configuration'))
        self.events.append(ev)
        self._set(config)
        r.configs.append((float(t), source, config.name))
        r.config, r.source = config, source
        if entry is not None:
            r.reference_worst = self._reference_worst(entry)
        actions.append(Apply(config, source, self.task.name, live=self.phase == 'run',
                             why=ev.message))
        if self.phase != 'run':
            # Before the task starts: the servos turn to the contingency's angles and its
            # tracking point moves to the start first.
            self._move_to_start(t, self._eta)
            return actions
        task = self.task
        t_task = t - r.t_start
        left = task.total_duration() - t_task
        deadline = self.deadline_for(0.5 * left)
        t0 = t_task + deadline * self.pace()
        if deadline < self.s.min_deadline or t0 >= task.total_duration() - 2.0 * task.dt:
            actions.append(Note('warn', f'{task.name}: too little of the task left to refine '
                                'it; flying the contingency'))
            if self.s.lookahead and self.index + 1 < len(self.tasks):
                self._want_lookahead(self.index + 1, math.nan, actions)
            return actions
        estimate = self.estimator.estimate(task.current)
        self._want(Request(self._next_id(), 'fault', self.index,
                           replace(task.rest(t0), current=tuple(float(v) for v in estimate)),
                           config, health, deadline, self.search_rate_hz), actions)
        return actions

    def parameters_done(self, ok: bool, message: str = '') -> None:
        """A parameter change the node sent was acknowledged (or refused)."""
        self.pending = max(0, self.pending - 1)
        if not ok and self.record is not None:
            self.record.applied = False
            self.record.message = f'{self.record.message}; {message}' if self.record.message \
                else message

    # -- the end -------------------------------------------------------------------------
    def _verdict(self):
        reasons = []
        for r in self.records:
            rms = r.metrics.rms if r.metrics else math.nan
            if math.isfinite(r.tolerance) and rms > r.tolerance:
                reasons.append(f'{r.name} tracked with RMS {100 * rms:.2f} cm, above its '
                               f'tolerance {100 * r.tolerance:.2f} cm')
            elif math.isfinite(r.reference_worst) and \
                    rms > self.s.degrade_factor * r.reference_worst:
                reasons.append(f'{r.name} tracked with RMS {100 * rms:.2f} cm, over '
                               f'{self.s.degrade_factor:g} x the {100 * r.reference_worst:.2f} '
                               'cm worst case of its configuration on the test set')
        if reasons:
            return 'degraded', 'mission degraded: ' + '; '.join(reasons), tuple(reasons)
        return 'complete', 'mission complete', ()

    def _finish(self, verdict, message, actions, reasons=()):
        self.phase = 'done'
        self.verdict = Finished(verdict, message, tuple(reasons))
        actions.append(self.verdict)

    def abort(self, message: str) -> Finished:
        """End the mission now as failed (e.g. the node's own checks); returns the Finished."""
        actions: list[Finished] = []
        self._finish('failed', message, actions)
        return actions[0]

    def _angle_error(self, azimuth, elevation):
        if self._target is None:
            return 0.0
        free = ~self.health.stuck
        err = np.maximum(np.abs(np.asarray(azimuth) - self._target[0]),
                         np.abs(np.asarray(elevation) - self._target[1]))
        return float(np.max(err[free])) if np.any(free) else 0.0
