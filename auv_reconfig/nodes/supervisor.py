"""Supervisor node: runs the mission — reference, reconfiguration at every task change, faults.

It loads the mission YAML (``mission_file``) and, driven by ``odom``, publishes
on ``reference`` the reference of the next control step (one step ahead,
stamped t_{k+1}, so the lockstep loop never waits for it). The mission logic is
``core.sequencer.MissionSequencer``; this node does its I/O:

* Reconfiguration. While task k flies it asks ``<optimizer_node>/reconfigure``
  for task k + 1 (look-ahead), with a deadline that fits in what is left of
  task k at the measured real-time factor, so at the task change the answer
  is there and only the servos and a settle separate the tasks. The first task,
  or a look-ahead that is late, failed or no longer valid, falls back to hold
  and ask. If the optimizer is absent (not there within ``optimizer_wait``
  s), refuses, fails or times out, the mission goes on with the current
  configuration and says so (log + ReconfigurationEvent success=false); when
  it comes back it is used again.
* Applying a configuration: thruster-angle setpoints (``thruster_setpoint``,
  latched) and one atomic parameter change of the controller's gains and
  tracking point (``<controller_node>/set_parameters_atomically``; it blends
  them). At each task change it sets the task's planned current on the
  simulator and as the controller's estimate.
* Thruster faults: ``/diagnostics`` from the allocator says a thruster failed
  (the allocator has already re-allocated without it). The supervisor asks for
  the rest of the task over the healthy thrusters (the request carries the
  health) and applies the answer live, without stopping; look-ahead answers
  computed for the old health are dropped and asked again. A mission file's
  ``faults:`` (and the ``faults`` parameter) are injected into the simulated
  plant at their task times through ``<simulator_node>/inject_fault``.
* One optimizer request at a time (the optimizer refuses a second one):
  a fault re-optimisation cancels a look-ahead in flight (``~/cancel``).
* Start: the mission starts once no other supervisor is on this namespace
  (else it exits with status 2 naming the domain) and, with
  ``wait_for_recorder``, once the recorder reports every suite topic matched
  (``recorder_status``), so the bag misses nothing.
* Output: ``mission_status`` at ``status_rate_hz`` (sim time) and on every
  change, one ``reconfiguration`` event per decision; when the last task ends
  it writes ``results_file`` (JSON, per task and per reconfiguration) and
  exits with status 0 — 1 when the mission was aborted (tracking error above
  ``abort_error``) or failed (a task's RMS above ``max_task_rms``).
"""

import json
import math
import os
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_reconfig.core.configuration import resolve_configuration
from auv_reconfig.core.faults import ThrusterHealth, check_schedule, parse_fault_spec
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.sequencer import MissionSequencer, mission_tasks
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import names
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import Param, declare, resolve_path
from auv_reconfig.ros.qos import LATCHED_QOS, LOOP_QOS, STATUS_QOS
from auv_reconfig.ros.runner import entry, run
from auv_reconfig_interfaces.msg import (
    EnsembleFitness,
    MissionStatus,
    PropulsionConfig,
    ReconfigurationEvent,
    RecorderStatus,
    TaskFitness,
    TaskSpec,
)
from auv_reconfig_interfaces.srv import InjectFault, Reconfigure

# Request kinds by priority: a fault's re-optimisation before everything.
PRIORITY = {'fault': 0, 'task': 1, 'lookahead': 2}
CLASH_CHECK_AFTER = 1.0  # wall s of discovery before looking for another supervisor


def _node_name(value):
    parts = str(value).strip('/').split('/')
    if not value or not all(p and (p[0].isalpha() or p[0] == '_')
                            and all(c.isalnum() or c == '_' for c in p) for p in parts):
        return f'must be a node name (letters, digits, _; / between namespaces), got {value!r}'
    return None


PARAMS = [
    Param('mission_file', 'config/missions/tidal_turbine.yaml', 'mission YAML (absolute, or '
          'relative to the cwd or the package share dir)', read_only=True),
    Param('initial_configuration', '', 'configuration flown before the first answer: a '
          'name in the vehicle file, a configuration YAML (auv-reconfig optimize writes '
          'one), or empty for the baseline', read_only=True),
    Param('control_rate_hz', 50.0, 'control rate of every task, Hz (0: the mission file\'s); '
          'must match the simulator\'s 1/dt', lo=0.0, hi=1000.0, read_only=True),
    Param('task_count', 0, 'run only the first N tasks (0: all)', lo=0, hi=1000,
          read_only=True),
    Param('lookahead', True, 'ask for the next task\'s configuration while the current one '
          'flies (false: hold and ask at every task change)', read_only=True),
    Param('lookahead_tolerance', 0.5, 'm: a look-ahead answer is used only when the vehicle '
          'ends within this of the next task\'s start', lo=0.0, hi=100.0),
    Param('lookahead_margin', 0.7, 'share of the wall time left of a task a look-ahead '
          'search may take', lo=0.05, hi=1.0),
    Param('ensemble', 0, 'truth plants per candidate in the requests (0: the optimizer\'s '
          'default; 1: the nominal model only)', lo=0, hi=64),
    Param('beta', 0.0, 'weight of the worst plant in the requests (0: the optimizer\'s '
          'default)', lo=0.0, hi=100.0),
    Param('faults', [''], 'faults to inject into the simulated plant besides the mission '
          'file\'s: "<thruster>[=<kind>[:<value>]]@<task>:<seconds>"', read_only=True),
    Param('optimizer_wait', 60.0, 'wall s to wait for the optimizer service to appear '
          'before going on without it', lo=0.0, hi=3600.0),
    Param('optimizer_timeout', 120.0, 'wall s to wait for an optimizer answer', lo=0.1,
          hi=3600.0),
    Param('parameter_timeout', 10.0, 'wall s to wait for a set_parameters answer', lo=0.1,
          hi=600.0),
    Param('settle_time', 1.5, 'sim s to hold after a configuration is applied (>= the '
          'controller blend_time)', lo=0.0, hi=600.0),
    Param('start_tolerance', 0.05, 'm: the tracking point must be this close to the task '
          'start before it starts', lo=0.0, hi=10.0),
    Param('settle_speed', 0.01, 'm/s: the vehicle counts as at rest below this speed',
          lo=0.0, hi=10.0),
    Param('settle_rate', 0.01, 'rad/s: ... and below this angular rate', lo=0.0, hi=10.0),
    Param('settle_timeout', 30.0, 'sim s after which the task starts even if not settled',
          lo=0.0, hi=3600.0),
    Param('angle_tolerance_deg', 0.5, 'deg: thruster angles count as reached within this',
          lo=1e-4, hi=45.0),
    Param('status_rate_hz', 2.0, 'mission status rate, Hz of sim time', lo=0.01, hi=100.0),
    Param('abort_error', 20.0, 'm: tracking error that aborts the mission', lo=0.1,
          hi=1000.0),
    Param('max_task_rms', 0.5, 'm: a task flown with a larger tracking RMS fails the '
          'mission (exit status 1, state "failed")', lo=0.001, hi=1000.0),
    Param('wait_for_recorder', False, 'start the mission only once the recorder reports '
          'every suite topic matched', read_only=True),
    Param('recorder_wait', 60.0, 'wall s to wait for the recorder before starting anyway '
          '(with an error: the bag then misses the start)', lo=0.0, hi=3600.0),
    Param('results_file', '', 'JSON file for the per-task results (empty: none)'),
    Param('optimizer_node', names.OPTIMIZER, 'node name (relative to this namespace) of the '
          'optimizer whose ~/reconfigure this supervisor calls', read_only=True,
          check=_node_name),
    Param('controller_node', names.CONTROLLER, 'node name of the controller whose gains this '
          'supervisor sets', read_only=True, check=_node_name),
    Param('simulator_node', names.SIMULATOR, 'node name of the simulator whose current this '
          'supervisor sets and into which it injects faults', read_only=True,
          check=_node_name),
    Param('allocator_node', names.ALLOCATOR, 'node name of the allocator whose /diagnostics '
          'report the thrusters\' health', read_only=True, check=_node_name),
]


def _double_array(name, values):
    return Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v)
                                                                       for v in values]))


class SupervisorNode(SuiteNode):
    """Mission supervisor (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.SUPERVISOR, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.p = p
        self.mission = load_mission(resolve_path(p['mission_file'], 'mission_file'))
        self.vehicle = self.mission.vehicle
        self.names = self.vehicle.thrusters.names
        tasks = mission_tasks(self.mission, float(p['control_rate_hz']), int(p['task_count']))
        self.dt_ns = cv.seconds_to_ns(tasks[0].dt)
        try:
            start = resolve_configuration(self.vehicle, p['initial_configuration'])
        except ValueError as exc:
            raise ValueError(f'initial_configuration: {exc}') from None
        extra = []
        for spec in p['faults']:
            if spec:
                try:
                    extra.append(parse_fault_spec(spec, self.vehicle.thrusters))
                except ValueError as exc:
                    raise ValueError(f'faults: {exc}') from None
        names_ = [t.name for t in tasks]
        self.scheduled = [f for f in (*self.mission.faults, *extra) if f.task in names_]
        for f in extra:
            check_schedule(f, tasks, 'faults')
        self.seq = MissionSequencer(self.vehicle, tasks, start,
                                    settle_time=p['settle_time'],
                                    start_tolerance=p['start_tolerance'],
                                    settle_timeout=p['settle_timeout'],
                                    settle_speed=p['settle_speed'],
                                    settle_rate=p['settle_rate'],
                                    angle_tolerance=math.radians(p['angle_tolerance_deg']),
                                    lookahead=bool(p['lookahead']),
                                    lookahead_tolerance=p['lookahead_tolerance'])
        self.exit_code = None
        self._started_wall = time.monotonic()
        self._gate = 'clash'  # checks before the first reference goes out
        self._recorder = None  # latest RecorderStatus
        self._recorder_missing = []  # loop topics the recorder has not matched yet
        self._last_stamp = None
        self._odd_step, self._odd_steps = None, 0  # a simulator step other than the mission's
        self._sent = []  # reference messages of the current and the next step
        self._state = None  # (stamp, azimuth, elevation, thrust) of the latest thruster state
        self._integrals = {}  # stamp -> the controller's integral acceleration used at it
        self._wanted = {}  # kind -> request spec waiting to be sent
        self._request = None  # dict of the call in flight
        self._waiting_since = None  # wall time the optimizer wait began (hold and ask)
        self._params = []  # [(future, wall sent, what)]
        self._deferred = []  # parameter changes waiting for their service to appear
        self._next_status = 0.0
        self._periods = []
        self._last_wall = None
        self._now = 0.0
        self._rtf = None  # (sim, wall) anchor of the measured real-time factor
        self._rtf_value = 1.0
        self._health = ThrusterHealth.healthy(self.vehicle.thrusters.n)
        self._injected = set()
        self._fault_log = []  # what happened to the thrusters, for the results

        self.pub_ref = self.create_publisher(MultiDOFJointTrajectory, names.REFERENCE,
                                             LOOP_QOS)
        self.pub_setpoint = self.create_publisher(JointState, names.THRUSTER_SETPOINT,
                                                  LATCHED_QOS)
        self.pub_status = self.create_publisher(MissionStatus, names.MISSION_STATUS,
                                                STATUS_QOS)
        self.pub_event = self.create_publisher(ReconfigurationEvent, names.RECONFIGURATION,
                                               LATCHED_QOS)
        self.client = self.create_client(Reconfigure, names.private(p['optimizer_node'],
                                                                     names.RECONFIGURE))
        self.cancel_client = self.create_client(Trigger, names.private(p['optimizer_node'],
                                                                         names.CANCEL))
        # Atomically: a configuration is applied whole or not at all.
        self.ctrl_params = self.create_client(
            SetParametersAtomically, names.private(p['controller_node'],
                                                   'set_parameters_atomically'))
        self.sim_params = self.create_client(
            SetParametersAtomically, names.private(p['simulator_node'],
                                                   'set_parameters_atomically'))
        self.inject = self.create_client(InjectFault, names.private(p['simulator_node'],
                                                                     names.INJECT_FAULT))
        self.create_subscription(JointState, names.THRUSTER_STATE, self._on_state, LOOP_QOS)
        self.create_subscription(Odometry, names.ODOM, self._on_odom, LOOP_QOS)
        self.create_subscription(AccelStamped, names.CONTROL_INTEGRAL, self._on_integral,
                                 LOOP_QOS)
        self.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics,
                                 STATUS_QOS)
        self.create_subscription(RecorderStatus, names.RECORDER_STATUS, self._on_recorder,
                                 LATCHED_QOS)
        self._allocator = self.resolve_topic_name(p['allocator_node'])  # its full name
        self.create_timer(0.05, self._on_wall_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'mission {self.mission.name}: {len(tasks)} tasks '
            f'({", ".join(t.name for t in tasks)}) at {1.0 / tasks[0].dt:g} Hz, vehicle '
            f'{self.vehicle.name}, look-ahead {"on" if p["lookahead"] else "off"}'
            f'{", faults " + str(len(self.scheduled)) if self.scheduled else ""}; waiting for '
            'odometry')
        self._publish_status('waiting for the simulator')

    def _on_change(self, new):
        for key in ('optimizer_wait', 'optimizer_timeout', 'parameter_timeout',
                    'status_rate_hz', 'abort_error', 'max_task_rms', 'ensemble', 'beta',
                    'lookahead_margin', 'recorder_wait', 'results_file'):
            if key in new:
                self.p[key] = new[key]
        for key in ('settle_time', 'start_tolerance', 'settle_timeout', 'settle_speed',
                    'settle_rate', 'lookahead_tolerance'):
            if key in new:
                setattr(self.seq, key, float(new[key]))
        if 'angle_tolerance_deg' in new:
            self.seq.angle_tolerance = math.radians(new['angle_tolerance_deg'])

    # -- start gates -------------------------------------------------------------------
    def _gates_open(self):
        """True once the clash check passed and the recorder (when awaited) is ready."""
        if self._gate is None:
            return True
        waited = time.monotonic() - self._started_wall
        if self._gate == 'clash':
            if waited < CLASH_CHECK_AFTER:
                return False
            mine = self.get_namespace()
            others = [n for n, ns in self.get_node_names_and_namespaces()
                      if n == names.SUPERVISOR and ns == mine]
            if len(others) > 1:
                domain = os.environ.get('ROS_DOMAIN_ID', '0')
                self._finish(2, f'another supervisor runs in namespace {mine} on ROS domain '
                             f'{domain}: refusing to start (choose another domain or namespace)',
                             state='aborted', write=False)
                return False
            self._gate = 'recorder' if self.p['wait_for_recorder'] else None
        if self._gate == 'recorder':
            r = self._recorder
            if r is not None and r.ready and self._recorder_covers(r):
                self.get_logger().info(f'recorder ready: {len(r.topics)} topics matched')
                self._gate = None
            elif waited > self.p['recorder_wait']:
                missing = ', '.join(self._recorder_missing) or 'its status'
                self.get_logger().error(f'recorder not ready after {self.p["recorder_wait"]:g} '
                                        f's (not matched: {missing}): starting anyway, the bag '
                                        'may miss the start')
                self._gate = None
            else:
                return False
        return self._gate is None

    def _recorder_covers(self, status):
        """The recorder matched every publisher of the loop, and every other one seen.

        The loop's nodes publish from their start, so each of their topics must have
        as many matched publishers as ``names.PUBLISHERS`` lists (a late discovery would
        lose the first steps); the optimizer's topics as many as this node sees.
        """
        got = dict(zip(status.topics, status.matched_publishers, strict=False))
        need = {}
        for node, topics in names.PUBLISHERS.items():
            for t in topics:
                name = self.resolve_topic_name(t)
                if node in names.LOOP_NODES:
                    need[name] = need.get(name, 0) + 1
                else:
                    need[name] = max(need.get(name, 0), self.count_publishers(name))
        self._recorder_missing = sorted(t for t, n in need.items() if got.get(t, 0) < n)
        return not self._recorder_missing

    def _on_recorder(self, msg):
        self._recorder = msg

    # -- loop ----------------------------------------------------------------------
    def _on_state(self, msg):
        try:
            az, el = cv.angles_from_joint_state(msg, self.names)
            thrust = cv.thrust_from_joint_state(msg, self.names)
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster state: {exc}', throttle_duration_sec=5.0)
            return
        self._state = (cv.time_to_ns(msg.header.stamp), az, el, thrust)

    def _on_integral(self, msg):
        stamp, w = cv.time_to_ns(msg.header.stamp), cv.accel_from_msg(msg)
        self._integrals[stamp] = w
        for old in [s for s in self._integrals if s < stamp - 4 * self.dt_ns]:
            del self._integrals[old]
        # The integral of step k is computed after its odometry: a task that started at
        # this step takes its start integral now.
        rec = self.seq.record
        if rec is not None and rec.w0 is None and rec.x0 is not None \
                and round(rec.t_start * 1e9) == stamp:
            rec.w0 = [float(v) for v in w]

    def _on_odom(self, msg):
        if self.exit_code is not None or not self._gates_open():
            return
        stamp = cv.time_to_ns(msg.header.stamp)
        if self._last_stamp is not None:
            if stamp == self._last_stamp:
                # The simulator offered the same step again (the loop is not closed yet):
                # offer this step's reference and the next one again too.
                for ref in self._sent:
                    self.pub_ref.publish(ref)
                return
            if stamp != self._last_stamp + self.dt_ns:
                step = stamp - self._last_stamp
                self._odd_steps = self._odd_steps + 1 if step == self._odd_step else 1
                self._odd_step = step
                if step > 0 and self._odd_steps >= 3:
                    self._finish(2, f'the simulator steps every {step * 1e-9:g} s but this '
                                 f'mission runs at {1e9 / self.dt_ns:g} Hz (dt '
                                 f'{self.dt_ns * 1e-9:g} s): make the simulator\'s dt and '
                                 'control_rate_hz agree', state='aborted', write=False)
                    return
                self.get_logger().warn(
                    f'odometry stamp {stamp * 1e-9:.4f} s does not follow '
                    f'{self._last_stamp * 1e-9:.4f} s by the mission step '
                    f'{self.dt_ns * 1e-9} s (simulator dt or a reset?)',
                    throttle_duration_sec=5.0)
        if self._state is None:
            return  # need the thruster state of the step first
        try:
            eta, nu = cv.state_from_odometry(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignored odometry: {exc}', throttle_duration_sec=5.0)
            return
        wall = time.monotonic()
        if self._last_wall is not None:
            self._periods.append(wall - self._last_wall)
        self._last_wall = wall
        _, az, el, thrust = self._state
        t = stamp * 1e-9
        self._measure_rtf(t, wall)
        self._now = t
        first = self._last_stamp is None or stamp < self._last_stamp
        w = self._integrals.get(stamp)  # usually not here yet: see _on_integral
        (pose, vel, acc), actions = self.seq.step(t, eta, nu, thrust, az, el, wall, w)
        ref = cv.reference_msg(stamp + self.dt_ns, pose, vel, acc)
        if first:
            # Nothing was published one step ahead of the first step: it holds there too.
            self._sent = [cv.reference_msg(stamp, pose, np.zeros(6), np.zeros(6)), ref]
            self.pub_ref.publish(self._sent[0])
        else:
            self._sent = [self._sent[-1], ref]
        self._last_stamp = stamp
        self.pub_ref.publish(ref)
        for action, arg in actions:
            getattr(self, f'_do_{action}')(arg)
        self._inject_due(t)
        if self.seq.last_error > self.p['abort_error'] and self.seq.phase != 'done':
            self._finish(1, f'aborted: tracking error {self.seq.last_error:.2f} m exceeds '
                         f'abort_error {self.p["abort_error"]} m', state='aborted')
            return
        if t >= self._next_status:
            self._next_status = t + 1.0 / self.p['status_rate_hz']
            self._publish_status()

    def _measure_rtf(self, t, wall):
        if self._rtf is None or t < self._rtf[0]:
            self._rtf = (t, wall)
            return
        dt_sim, dt_wall = t - self._rtf[0], wall - self._rtf[1]
        if dt_wall >= 2.0:
            self._rtf_value = dt_sim / dt_wall
            self._rtf = (t, wall)

    # -- requests ----------------------------------------------------------------------
    def _want(self, kind, **spec):
        self._wanted[kind] = spec
        self._dispatch()

    def _dispatch(self):
        """Send the most urgent wanted request, or cancel a less urgent one in flight."""
        if not self._wanted:
            return
        kind = min(self._wanted, key=PRIORITY.get)
        if self._request is not None:
            if PRIORITY[kind] < PRIORITY[self._request['kind']] and not self._request['cancel']:
                self._request['cancel'] = True
                if self.cancel_client.service_is_ready():
                    self.cancel_client.call_async(Trigger.Request())
            return
        if not self.client.service_is_ready():
            return
        spec = self._wanted.pop(kind)
        req = Reconfigure.Request()
        req.task = cv.task_to_msg(spec['task'], TaskSpec)
        req.current = cv.config_to_msg(self.seq.config, PropulsionConfig)
        req.vehicle = self.vehicle.name
        b = self.mission.budget
        req.population, req.generations = int(b.population), int(b.generations)
        req.deadline, req.seed = float(spec['deadline']), int(b.seed)
        req.ensemble, req.beta = int(self.p['ensemble']), float(self.p['beta'])
        cv.health_to_request(req, self._health)
        sent = time.monotonic()
        future = self.client.call_async(req)
        self._request = dict(spec, kind=kind, future=future, sent=sent, cancel=False)
        if kind == 'task':
            self.seq.record.wall_request = sent
            self.seq.event.wall_request = sent
        else:
            spec['event'].wall_request = sent
            spec['event'].t_request = self._now
        self.when_done(future, self._on_answer)

    def _deadline_for(self, sim_seconds):
        """Wall s a search may take when the answer is needed in ``sim_seconds`` of sim time."""
        budget = float(self.mission.budget.deadline) or 0.0
        wall = self.p['lookahead_margin'] * sim_seconds / max(self._rtf_value, 1e-3)
        return max(0.5, min(wall, budget)) if budget else max(0.5, wall)

    def _on_answer(self, future):
        req = self._request
        if req is None or future is not req['future']:
            return  # timed out earlier
        self._request = None
        try:
            if future.cancelled():
                result = (False, None, 'optimizer call cancelled', {})
            elif future.exception() is not None:
                result = (False, None, f'optimizer call failed: {future.exception()}', {})
            else:
                result = self._read_answer(future.result())
            self._deliver(req, *result)
        finally:
            self._dispatch()

    def _read_answer(self, res):
        if not res.success:
            return False, None, f'optimizer refused: {res.message}', {}
        try:
            config = cv.config_from_msg(res.chosen, self.vehicle, 'chosen')
        except ValueError as exc:
            return False, None, f'optimizer answer unusable: {exc}', {}
        old, new = res.current_ensemble.objective, res.chosen_ensemble.objective
        info = {'predicted_old': cv.fitness_from_msg(res.current_fitness),
                'predicted_new': cv.fitness_from_msg(res.chosen_fitness),
                'predicted_old_ensemble': cv.ensemble_from_msg(res.current_ensemble),
                'predicted_new_ensemble': cv.ensemble_from_msg(res.chosen_ensemble),
                'predicted_gain': (old - new) / old if old > 0 else 0.0,
                'generations': res.generations_done, 'stopped_by': res.stopped_by,
                'evaluations': res.evaluations, 'wall_time': res.wall_time,
                'cached': res.cached}
        return True, config, res.message, info

    def _deliver(self, req, success, config, message, info):
        wall = time.monotonic()
        kind = req['kind']
        if kind == 'task':
            self._waiting_since = None
            self._answer(success, config, message, info, wall)
        elif kind == 'lookahead':
            ev = req['event']
            action = self.seq.lookahead_answer(req['index'], ev, success, config, message, wall,
                                               info, t=self._now)
            # One call site per severity: rclpy raises when a site logs at a second one.
            if ev.success or success:
                self.get_logger().info(f'look-ahead for {ev.task}: {ev.message or message}')
            else:
                self.get_logger().warn(f'look-ahead for {ev.task}: {ev.message or message}')
            if action is not None and action[0] == 'reask':
                self._ask(action[1])
            elif action is not None:  # it was already being held for
                self._after_answer(success, config, message)
                self._do_apply(action[1])
            elif ev.health is not self.seq.health and req['index'] > self.seq.index:
                self._ask_lookahead(req['index'])  # again, for the health now known
        else:
            action = self.seq.fault_answer(req['event'], success, config, message, wall, info,
                                           t=self._now)
            ev = req['event']
            self._publish_event(ev)
            if action is None:
                self.get_logger().warn(f'{ev.task}: re-optimisation after the fault gave no '
                                       f'usable answer ({message}); flying on re-allocated')
                self._ask_lookahead(self.seq.index + 1)
                return
            self.get_logger().warn(f'{ev.task}: applying {config.name} live after the fault: '
                                   f'{message}')
            self._apply(config, 'live after the fault')
            self._ask_lookahead(self.seq.index + 1)

    def _answer(self, success, config, message, info, wall):
        action = self.seq.answer(success, config, message, wall, info, t=self._now)
        if action is None:
            return
        self._after_answer(success, config, message)
        self._do_apply(action[1])

    def _after_answer(self, success, config, message):
        rec = self.seq.record
        if success:
            self.get_logger().info(f'{rec.name}: applying {config.name} '
                                   f'(answer after {rec.latency:.2f} s): {message}')
        else:
            self.get_logger().warn(f'{rec.name}: {message}; going on with the current '
                                   f'configuration {self.seq.config.name}')

    # -- actions -------------------------------------------------------------------
    def _do_request(self, task):
        rec = self.seq.record
        self._set_current(task)
        inflight = self._request is not None and self._request['kind'] == 'lookahead' and \
            self._request['index'] == rec.index
        if inflight:
            self.get_logger().info(f'task {rec.index + 1}/{len(self.seq.tasks)} {task.name}: '
                                   'holding station for the look-ahead answer still on its way')
            self._waiting_since = time.monotonic()
            self._publish_status('reconfiguring: waiting for the look-ahead answer')
            return
        self._ask(task)

    def _ask(self, task):
        """Hold and ask: the held task's request with the mission's full budget."""
        rec = self.seq.record
        self.get_logger().info(f'task {rec.index + 1}/{len(self.seq.tasks)} {task.name}: '
                               'holding station, asking the optimizer')
        self._wanted.pop('lookahead', None)
        self._waiting_since = time.monotonic()
        self._want('task', task=task, deadline=float(self.mission.budget.deadline))
        self._publish_status('reconfiguring: waiting for the optimizer')

    def _do_lookahead(self, index):
        self._ask_lookahead(index)

    def _ask_lookahead(self, index):
        if not self.seq.lookahead or index >= len(self.seq.tasks):
            return
        task = self.seq.tasks[index]
        ev = self.seq.lookahead_request(index, self._now, time.monotonic())
        self._want('lookahead', task=task, index=index, event=ev,
                   deadline=self._deadline_for(self.seq.remaining(self._now)))

    def _do_apply(self, config):
        if self.seq.record.trigger == 'look_ahead':
            self._set_current(self.seq.task)
            self.get_logger().info(f'task {self.seq.index + 1}/{len(self.seq.tasks)} '
                                   f'{self.seq.task.name}: applying the look-ahead answer '
                                   f'{config.name} at once')
        self._apply(config, 'reconfiguring')

    def _do_apply_live(self, config):
        self._apply(config, 'live')

    def _apply(self, config, why):
        t = self.vehicle.thrusters
        az, el = t.clip_angles(config.azimuth, config.elevation)
        self.pub_setpoint.publish(cv.angle_setpoint_msg(self._last_stamp or 0, self.names,
                                                        az, el))
        self._set_parameters(self.ctrl_params, [
            _double_array('kp', config.kp), _double_array('kd', config.kd),
            _double_array('ki', config.ki),
            _double_array('tracking_point', config.tracking_point)], 'controller gains')
        self._publish_status(f'{why}: applying {config.name}')

    def _set_current(self, task):
        self._set_parameters(self.sim_params, [_double_array('current', task.current)],
                             'simulator current')
        self._set_parameters(self.ctrl_params, [_double_array('current', task.current)],
                             'controller current estimate')

    def _do_started(self, rec):
        ev = self.seq.event
        self.get_logger().info(
            f'task {rec.index + 1}/{len(self.seq.tasks)} {rec.name} started at '
            f't = {rec.t_start:.2f} s with {rec.config.name} ({ev.trigger}: '
            f'{rec.t_start - rec.t_change:.2f} s sim after the previous task, '
            f'{rec.wall_start - rec.wall_request:.2f} s wall after the request; angles within '
            f'{math.degrees(rec.angle_error):.3f} deg)')
        self._publish_event(ev)
        self._publish_status()

    def _do_done(self, _):
        worst = None
        for rec in self.seq.records:
            m = rec.metrics
            self.get_logger().info(f'{rec.name}: {m.steps}/{rec.steps} steps, rms '
                                   f'{m.rms:.4f} m, energy {m.energy:.1f} J, config '
                                   f'{rec.config.name}')
            if m.rms > self.p['max_task_rms'] and (worst is None or m.rms > worst[1]):
                worst = (rec.name, m.rms)
        if worst is not None:
            self._finish(1, f'failed: task {worst[0]} tracked with RMS {worst[1]:.3f} m, above '
                         f'max_task_rms {self.p["max_task_rms"]} m', state='failed')
        else:
            self._finish(0, 'mission complete', state='done')

    def _finish(self, code, message, state, write=True):
        self.seq.phase = 'done'
        periods = np.asarray(self._periods[1:] or [0.0]) * 1e3
        loop = (f'control period seen by the supervisor: mean {periods.mean():.2f} ms, p99 '
                f'{np.percentile(periods, 99):.2f} ms over {len(self._periods)} steps')
        if code == 0:  # one call site per severity (see _deliver)
            self.get_logger().info(f'{message}; {loop}')
        else:
            self.get_logger().error(f'{message}; {loop}')
        if write:
            self._write_results(code, message, periods)
        self._publish_status(f'{message}; {loop}', state=state)
        self.exit_code = code

    def finish(self, executor):
        """Let the last messages go out before the node is destroyed."""
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

    # -- faults ----------------------------------------------------------------------
    def _inject_due(self, t):
        r = self.seq.record
        if r is None or self.seq.phase != 'run':
            return
        for i, f in enumerate(self.scheduled):
            if i in self._injected or f.task != r.name or t - r.t_start < f.time:
                continue
            self._injected.add(i)
            if not self.inject.service_is_ready():
                self.get_logger().error(f'cannot inject {f.fault.describe()}: '
                                        f'{self.resolve_service_name(self.inject.srv_name)} '
                                        'not available')
                continue
            fault = f.fault
            req = InjectFault.Request(thruster=fault.thruster, kind=fault.kind,
                                      efficiency=float(fault.efficiency),
                                      azimuth_deg=math.degrees(fault.azimuth)
                                      if fault.kind == 'stuck_at' else 0.0,
                                      elevation_deg=math.degrees(fault.elevation)
                                      if fault.kind == 'stuck_at' else 0.0)
            self._fault_log.append({'t': t, 'event': 'injected', 'fault': fault.describe()})
            self.get_logger().warn(f'injecting {fault.describe()} at t = {t:.2f} s '
                                   f'({f.time:g} s into {f.task})')
            self.inject.call_async(req)

    def _on_diagnostics(self, msg):
        prefix = f'{self._allocator}: thruster '
        eff = self._health.efficiency.copy()
        stuck = self._health.stuck.copy()
        az, el = self._health.azimuth.copy(), self._health.elevation.copy()
        changed = []
        for st in msg.status:
            if not st.name.startswith(prefix) or st.hardware_id not in self.names:
                continue
            i = self.names.index(st.hardware_id)
            values = {kv.key: kv.value for kv in st.values}
            try:
                e = float(values.get('efficiency', '1'))
                s = values.get('stuck', 'false') == 'true'
                a = math.radians(float(values['azimuth_deg'])) if s else math.nan
                b = math.radians(float(values['elevation_deg'])) if s else math.nan
            except (KeyError, ValueError):
                continue
            if e != eff[i] or s != stuck[i]:
                changed.append(f'{st.hardware_id}: {st.message}')
            eff[i], stuck[i], az[i], el[i] = e, s, a, b
        if not changed:
            return
        self._health = ThrusterHealth.from_arrays(eff, stuck, az, el)
        what = '; '.join(changed)
        self._fault_log.append({'t': self._now, 'event': 'detected', 'fault': what})
        self.get_logger().error(f'thruster health changed ({what}): the allocator flies '
                                'without it; re-optimising the rest of the task')
        action = self.seq.fault(self._health, self._now, what)
        self._wanted.pop('lookahead', None)  # computed for the old health
        if action is None:
            return
        _, task, t_task = action
        # A deadline that lets the answer fly part of the task, for the rest of it from
        # where the vehicle will be when the answer comes.
        left = task.total_duration() - t_task
        deadline = self._deadline_for(0.5 * left)
        t0 = t_task + deadline * max(self._rtf_value, 1e-3)
        if t0 >= task.total_duration() - 2.0 * task.dt:
            self.get_logger().warn(f'{task.name}: too little of the task left to re-optimise '
                                   'it; flying on re-allocated')
            self._ask_lookahead(self.seq.index + 1)
            return
        ev = self.seq.fault_request(self._now, time.monotonic())
        self._want('fault', task=task.rest(t0), event=ev, deadline=deadline)

    # -- parameter changes on other nodes ----------------------------------------------
    def _set_parameters(self, client, params, what, since=None):
        if not client.service_is_ready():
            # At mission start the other nodes' parameter services may not be discovered
            # yet: retry from the wall timer until parameter_timeout, then refuse.
            since = time.monotonic() if since is None else since
            if time.monotonic() - since < self.p['parameter_timeout']:
                self.seq.pending += 1
                self._deferred.append((client, params, what, since))
                return
            srv = self.resolve_service_name(client.srv_name)
            self.seq.refused(f'{what}: {srv} not available')
            self.get_logger().error(f'cannot set {what}: {srv} not available')
            return
        self.seq.pending += 1
        future = client.call_async(SetParametersAtomically.Request(parameters=params))
        entry = [future, time.monotonic(), what]
        self._params.append(entry)
        self.when_done(future, lambda f, e=entry: self._on_params_done(f, e))

    def _on_params_done(self, future, entry):
        if entry not in self._params:
            return  # timed out already
        self._params.remove(entry)
        self.seq.pending -= 1
        exc = future.exception()
        if exc is not None:
            self.seq.refused(f'{entry[2]}: {exc}')
            return
        result = future.result().result
        if not result.successful:
            self.seq.refused(f'{entry[2]} refused: {result.reason}')
            self.get_logger().error(f'{entry[2]} refused: {result.reason}')

    def _on_wall_timer(self):
        if self.exit_code is not None:
            return
        if self._gate is not None:
            self._gates_open()
        now = time.monotonic()
        deferred, self._deferred = self._deferred, []
        for client, params, what, since in deferred:
            self.seq.pending -= 1
            self._set_parameters(client, params, what, since)
        self._dispatch()
        if self._waiting_since is not None and self._request is None and \
                'task' in self._wanted and now - self._waiting_since > self.p['optimizer_wait']:
            self._wanted.pop('task')
            self._waiting_since = None
            self._answer(False, None, 'optimizer absent: '
                         f'{self.resolve_service_name(self.client.srv_name)} not available after '
                         f'{self.p["optimizer_wait"]:g} s', None, now)
        req = self._request
        if req is not None:
            # The optimizer's process died (its service went): the answer will never come.
            if self.client.service_is_ready():
                req['seen'] = now
            gone = now - req.get('seen', req['sent']) > 2.0
            late = now - req['sent'] > self.p['optimizer_timeout']
            if gone or late:
                self._request = None
                self.client.remove_pending_request(req['future'])
                why = ('the optimizer went away while answering' if gone else
                       f'optimizer timed out after {self.p["optimizer_timeout"]:g} s')
                self._deliver(req, False, None, why, {})
                self._dispatch()
        for item in list(self._params):
            if now - item[1] > self.p['parameter_timeout']:
                self._params.remove(item)
                self.seq.pending -= 1
                self.seq.refused(f'{item[2]}: no answer after {self.p["parameter_timeout"]} s')
                self.get_logger().error(f'{item[2]}: no answer after '
                                        f'{self.p["parameter_timeout"]} s')

    # -- output --------------------------------------------------------------------
    def _publish_status(self, message='', state=None):
        msg = MissionStatus()
        msg.header.stamp = cv.ns_to_time(self._last_stamp or 0)
        msg.header.frame_id = cv.WORLD_FRAME
        msg.mission = self.mission.name
        msg.task_count = len(self.seq.tasks)
        msg.task_index = max(self.seq.index, 0)
        task = self.seq.task
        msg.task_name = task.name if task else ''
        msg.state = state or self.seq.state
        msg.task_time = float(self.seq.task_time(self._now))
        msg.tracking_error = float(self.seq.last_error)
        msg.configuration = self.seq.config.name
        msg.message = message
        self.pub_status.publish(msg)

    def _publish_event(self, ev):
        msg = ReconfigurationEvent()
        msg.header.stamp = cv.ns_to_time(self._last_stamp or 0)
        msg.header.frame_id = cv.WORLD_FRAME
        msg.task_name = ev.task
        msg.task_index = ev.task_index
        msg.trigger = ev.trigger
        msg.success = ev.success
        msg.applied = ev.applied
        msg.message = ev.message
        msg.old_config = cv.config_to_msg(ev.old_config, PropulsionConfig)
        msg.new_config = cv.config_to_msg(ev.config or ev.old_config, PropulsionConfig)
        info = ev.info
        for key in ('predicted_old', 'predicted_new'):
            f = info.get(key)
            if f:
                setattr(msg, key, TaskFitness(
                    tracking_ise=f['ise'], tracking_rms=f['rms'], energy=f['energy'],
                    saturation=f['saturation'], objective=f['objective'],
                    diverged=f['diverged'], rms_origin=f['rms_origin'], rms_bow=f['rms_bow']))
            e = info.get(f'{key}_ensemble')
            if e:
                setattr(msg, f'{key}_ensemble', EnsembleFitness(**e))
        msg.predicted_gain = float(info.get('predicted_gain', 0.0))
        msg.latency = float(ev.latency) if math.isfinite(ev.latency) else 0.0
        msg.generations = int(info.get('generations', 0))
        msg.evaluations = int(info.get('evaluations', 0))
        msg.cached = bool(info.get('cached', False))
        msg.interruption = float(ev.interruption) if math.isfinite(ev.interruption) else 0.0
        self.pub_event.publish(msg)

    def _write_results(self, code, message, periods):
        path = self.p['results_file']
        if not path:
            return
        out = {'mission': self.mission.name, 'mission_file': self.mission.source,
               'exit_code': code, 'message': message,
               'control_rate_hz': 1.0 / self.seq.tasks[0].dt,
               'supervisor_period_ms': {'mean': float(periods.mean()),
                                        'p99': float(np.percentile(periods, 99))},
               'tasks': [r.to_dict() for r in self.seq.records],
               'reconfigurations': [e.to_dict() for e in self.seq.events],
               'faults': self._fault_log,
               'health': self._health.to_dict(self.names)}
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix('.tmp')
        tmp.write_text(json.dumps(out, indent=2))
        tmp.replace(path)


def main(args=None):
    """Run the supervisor node; exit status 0 when the mission completed."""
    return run(SupervisorNode, args, name=names.SUPERVISOR)


console = entry(main)

if __name__ == '__main__':
    console()
