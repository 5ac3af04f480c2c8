"""Supervisor node: flies the mission plan — the I/O around ``core.policy.MissionPolicy``.

Every decision (the sequencing, the plan / refinement / contingency choice,
the deadlines, the verdict) is the policy's; this node converts messages into
its events and carries out the actions it returns:

* ``odom`` (with the latest ``thruster_state`` and ``control_integral``) is one
  control step: the policy returns the reference of the next step, published
  on ``reference`` one step ahead (stamped t_{k+1}, so the lockstep loop never
  waits for it).
* ``Apply``: thruster-angle setpoints (``thruster_setpoint``, latched) and one
  atomic parameter change of the controller's gains, tracking point and
  current estimate (``<controller_node>/set_parameters_atomically``; it blends
  them). ``SetCurrent`` also sets the task's current on the simulator.
* ``Ask``: a Reconfigure request to ``<optimizer_node>/reconfigure`` — the
  plan's configuration to refine, the task with the current the vehicle has
  seen, its deadline and search rate. One request at a time. A lost optimizer
  (its service gone, or back as a new process) gets the request again at
  once with the deadline that is left; an absent one means the mission flies
  the plan, said once in the log.
* ``/diagnostics`` from the allocator: a thruster's health changed: the policy
  applies the plan's contingency at once (the step count from the detection's
  stamp to the change is recorded). A mission file's ``faults:`` (and the
  ``faults`` parameter) are injected into the simulated plant at their task
  times through ``<simulator_node>/inject_fault``.
* Start: the mission starts once no other supervisor is on this namespace
  (else exit status 2 naming the domain) and, with ``wait_for_recorder``, once
  the recorder reports every suite topic matched, so the bag misses nothing.
* Output: ``mission_status`` at ``status_rate_hz`` (sim time) and on every
  change, one ``reconfiguration`` event per decision; at the end
  ``results_file`` (JSON: per task which configuration flew — planned,
  refined, contingency — with both objectives, per decision, the verdict) and
  the exit status of the verdict: 0 complete, 3 degraded, 1 failed.
* Markers: what a viewer draws of the mission is this node's, as it owns the
  mission, the reference and the configuration flown: on a wall-clock timer of
  ``visualization_rate_hz`` (not per control step) it publishes on
  ``visualization`` the mission's structure (the turbine, every task's reference
  path and waypoints, the flying one darker), the tracking point of the
  configuration on the vehicle, its reference and the error between them, and
  the task's name and time (``core.scene``); the structure, which changes only
  with the task, in every ``STRUCTURE_EVERY``-th array and at each task change.
"""

import json
import math
import os
import time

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
from visualization_msgs.msg import MarkerArray

from auv_reconfig.core import defaults
from auv_reconfig.core.configuration import resolve_configuration
from auv_reconfig.core.faults import ThrusterHealth, check_schedule, parse_fault_spec
from auv_reconfig.core.files import write_atomic
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plan import default_plan_path, load_plan
from auv_reconfig.core.policy import (
    Answer,
    Apply,
    Ask,
    Cancel,
    Finished,
    MissionPolicy,
    Note,
    Observation,
    PolicySettings,
    SetCurrent,
    Started,
    mission_tasks,
)
from auv_reconfig.core.scene import TEXT_COLOR, Shape, mission_shapes, tracking_shapes
from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import markers
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare, resolve_path
from auv_reconfig.ros.qos import LATCHED_QOS, LOOP_QOS, STATUS_QOS, VISUAL_QOS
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

CLASH_CHECK_AFTER = 1.0  # wall s of discovery before looking for another supervisor
STRUCTURE_EVERY = 4  # the mission's structure goes out with every 4th marker array
GONE_AFTER = 2.0  # wall s without the optimizer's service before its request is lost
# wall s a new optimizer process must have been in the graph before a lost request goes to
# it: its progress publisher can be discovered before its service's request reader (seen
# under load: a request sent 0.2 s before the new server existed was lost).
RESEND_SETTLE = 0.5


def _node_name(value):
    parts = str(value).strip('/').split('/')
    if not value or not all(p and (p[0].isalpha() or p[0] == '_')
                            and all(c.isalnum() or c == '_' for c in p) for p in parts):
        return f'must be a node name (letters, digits, _; / between namespaces), got {value!r}'
    return None


PARAMS = [
    Param('mission_file', defaults.MISSION, 'mission YAML (absolute, or '
          'relative to the cwd or the package share dir)', read_only=True),
    Param('vehicle_file', '', 'vehicle YAML instead of the mission\'s (empty: the mission\'s)',
          read_only=True),
    Param('plan_file', '', 'the mission plan (auv-reconfig plan writes it; empty: the '
          'mission\'s own plan file)', read_only=True),
    Param('initial_configuration', '', 'configuration flown before the first task\'s is '
          'applied: a name in the vehicle file, a configuration YAML, or empty for the '
          'baseline', read_only=True),
    Param('control_rate_hz', defaults.CONTROL_RATE_HZ, 'control rate of every task, Hz (0: '
          'the mission file\'s); must match the simulator\'s 1/dt', lo=0.0, hi=1000.0,
          read_only=True),
    Param('task_count', 0, 'run only the first N tasks (0: all)', lo=0, hi=1000,
          read_only=True),
    Param('lookahead', True, 'refine the next task\'s planned configuration while one flies '
          '(false: fly the plan as it is)', read_only=True),
    Param('lookahead_tolerance', 0.5, 'm: a refinement flies only when the vehicle ends '
          'within this of the next task\'s start', lo=0.0, hi=100.0),
    Param('lookahead_margin', 0.7, 'share of the wall time left of a task a refinement may '
          'take', lo=0.05, hi=1.0),
    Param('max_deadline', 30.0, 'wall s a refinement may take at most', lo=0.5, hi=3600.0),
    Param('real_time_factor', defaults.REAL_TIME_FACTOR, 'the simulator\'s pace, sim s per '
          'wall s at most (0 or inf: unknown): a refinement\'s deadline assumes the loop may '
          'run this fast, not only as fast as measured', lo=0.0, allow_inf=True),
    Param('ensemble', 0, 'truth plants per candidate in the requests (0: the optimizer\'s '
          'default; 1: the nominal model only)', lo=0, hi=64),
    Param('beta', 0.0, 'weight of the worst plant in the requests (0: the optimizer\'s '
          'default)', lo=0.0, hi=100.0),
    Param('faults', [''], 'faults to inject into the simulated plant besides the mission '
          'file\'s: "<thruster>[=<kind>[:<value>]]@<task>:<seconds>"', read_only=True),
    Param('optimizer_grace', 10.0, 'wall s an answer may come after its deadline before the '
          'request is given up', lo=0.1, hi=3600.0),
    Param('parameter_timeout', 10.0, 'wall s to wait for a set_parameters answer', lo=0.1,
          hi=600.0),
    Param('settle_time', 1.5, 'sim s to hold after a configuration is applied (>= the '
          'controller blend_time)', lo=0.0, hi=600.0),
    Param('start_tolerance', 0.05, 'm: the tracking point must be this close to the task '
          'start before it starts', lo=0.0, hi=10.0),
    Param('settle_speed', 0.02, 'm/s: the vehicle counts as at rest below this speed '
          '(low-passed over 0.5 s)', lo=0.0, hi=10.0),
    Param('settle_rate', 0.02, 'rad/s: ... and below this yaw rate (roll and pitch are left '
          'to the restoring moment)', lo=0.0, hi=10.0),
    Param('settle_timeout', 30.0, 'sim s after which the task starts even if not settled',
          lo=0.0, hi=3600.0),
    Param('transfer_accel', 0.1, 'm/s^2 (and rad/s^2): peak acceleration of the move that '
          'brings a new configuration\'s tracking point to the next task\'s start',
          lo=0.01, hi=2.0),
    Param('angle_tolerance_deg', 0.5, 'deg: thruster angles count as reached within this',
          lo=1e-4, hi=45.0),
    Param('status_rate_hz', 2.0, 'mission status rate, Hz of sim time', lo=0.01, hi=100.0),
    Param('abort_error', 20.0, 'm: tracking error that aborts the mission (failed)', lo=0.1,
          hi=1000.0),
    Param('max_task_rms', 0.5, 'm: a task flown with a larger tracking RMS fails the '
          'mission (exit status 1)', lo=0.001, hi=1000.0),
    Param('degrade_factor', 2.0, 'a task flown above this many times the test-set worst RMS '
          'of its configuration makes the mission degraded (exit status 3), as one flown '
          'above its tolerance does', lo=1.0, hi=1000.0),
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
    Param('visualization_rate_hz', 4.0, 'wall Hz of the mission markers on visualization; '
          '0: none', lo=0.0, hi=50.0),
]
_POLICY = {'settle_time', 'start_tolerance', 'settle_timeout', 'settle_speed', 'settle_rate',
           'transfer_accel', 'lookahead_tolerance', 'lookahead_margin', 'max_deadline',
           'real_time_factor', 'abort_error', 'max_task_rms', 'degrade_factor'}


def _double_array(name, values):
    return Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v)
                                                                       for v in values]))


def policy_settings(p):
    """The PolicySettings of the supervisor's parameters ``p``."""
    return PolicySettings(**{k: float(p[k]) for k in _POLICY},
                          angle_tolerance=math.radians(p['angle_tolerance_deg']),
                          lookahead=bool(p['lookahead']))


class SupervisorNode(SuiteNode):
    """Mission supervisor (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.SUPERVISOR, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.p = p
        vehicle_file = resolve_path(p['vehicle_file'], 'vehicle_file') \
            if p['vehicle_file'] else None
        self.mission = load_mission(resolve_path(p['mission_file'], 'mission_file'),
                                    vehicle_file)
        self.vehicle = self.mission.vehicle
        self.names = self.vehicle.thrusters.names
        tasks = mission_tasks(self.mission, float(p['control_rate_hz']), int(p['task_count']))
        self.dt_ns = cv.seconds_to_ns(tasks[0].dt)
        plan_path = resolve_path(p['plan_file'], 'plan_file') if p['plan_file'] else \
            default_plan_path(self.mission)
        self.plan = load_plan(plan_path, self.mission)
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
        self.policy = MissionPolicy(self.vehicle, tasks, self.plan, policy_settings(p), start,
                                    self.mission.tolerances, self.mission.search_rate_hz)
        self.exit_code = None
        self._started_wall = time.monotonic()
        self._gate = 'clash'  # checks before the first reference goes out
        self._recorder = None  # latest RecorderStatus
        self._recorder_missing = []
        self._last_stamp = None
        self._odd_step, self._odd_steps = None, 0
        self._sent = []  # reference messages of the current and the next step
        self._state = None  # (stamp, azimuth, elevation, thrust) of the latest thruster state
        self._integral = None  # (stamp, w) of the latest controller integral
        self._request = None  # {'req', 'future', 'sent', 'seen', 'server'} in flight
        self._params = []  # [future, wall sent, what]
        self._deferred = []  # parameter changes waiting for their service to appear
        self._absent_said = False
        self._next_status = 0.0
        self._periods = []
        self._last_wall = None
        self._now = 0.0
        self._rtf = None  # (sim, wall) anchor of the measured real-time factor
        self._rtf_value = 1.0
        self._rtf_measured = False
        self._health = ThrusterHealth.healthy(self.vehicle.thrusters.n)
        self._injected = set()
        self._fault_log = []
        self._events_seen = 0  # policy events published so far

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
        self._progress_topic = self.resolve_topic_name(
            names.private(p['optimizer_node'], names.PROGRESS))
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
        self._start_visualization(float(p['visualization_rate_hz']))
        self.get_logger().info(
            f'mission {self.mission.name}: {len(tasks)} tasks '
            f'({", ".join(t.name for t in tasks)}) at {1.0 / tasks[0].dt:g} Hz, vehicle '
            f'{self.vehicle.name}, plan {plan_path} ({len(self.plan.contingencies)} '
            f'contingencies), refinement {"on" if p["lookahead"] else "off"}'
            f'{", faults " + str(len(self.scheduled)) if self.scheduled else ""}; waiting for '
            'odometry')
        if abs(self.plan.flight_rate_hz - 1.0 / tasks[0].dt) > 1e-9:
            self.get_logger().warn(f'the plan\'s test-set figures are at '
                                   f'{self.plan.flight_rate_hz:g} Hz, this mission flies at '
                                   f'{1.0 / tasks[0].dt:g} Hz')
        self._publish_status('waiting for the simulator')

    def _on_change(self, new):
        for key in ('parameter_timeout', 'status_rate_hz', 'ensemble', 'beta',
                    'optimizer_grace', 'recorder_wait', 'results_file'):
            if key in new:
                self.p[key] = new[key]
        for key in _POLICY:
            if key in new:
                setattr(self.policy.s, key, float(new[key]))
        if 'angle_tolerance_deg' in new:
            self.policy.s.angle_tolerance = math.radians(new['angle_tolerance_deg'])
        if 'visualization_rate_hz' in new:
            self._vis_timer = self.rate_timer(self._vis_timer,
                                              float(new['visualization_rate_hz']),
                                              self._on_visualization)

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
                self._refuse(f'another supervisor runs in namespace {mine} on ROS domain '
                             f'{domain}: refusing to start (choose another domain or namespace)')
                return False
            self._gate = 'recorder' if self.p['wait_for_recorder'] else None
        if self._gate == 'recorder':
            r = self._recorder
            # Its own writers must have matched the recorder too (``heard_by``): the
            # recorder's status only says its readers matched.
            if r is not None and r.ready and self._recorder_covers(r) and self.heard_by(
                    names.RECORDER, self.recorder_ends((self.pub_ref, self.pub_setpoint,
                                                        self.pub_status, self.pub_event))):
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
            stamp, az, el, thrust = cv.thruster_state_from_msg(msg, self.names)
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster state: {exc}', throttle_duration_sec=5.0)
            return
        self._state = (stamp, az, el, thrust)

    def _on_integral(self, msg):
        stamp, w = cv.time_to_ns(msg.header.stamp), cv.accel_from_msg(msg)
        self._integral = (stamp, w)
        # The integral of step k is computed after its odometry: a task that started at
        # this step takes its start integral now (the in-process comparison re-flies it).
        rec = self.policy.record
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
            if stamp != self._last_stamp + self.dt_ns and self._odd_stamp(stamp):
                return
        if self._state is None:
            return  # need the thruster state of the step first
        try:
            eta, nu = cv.state_from_odometry(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignored odometry: {exc}', throttle_duration_sec=5.0)
            return
        self._eta = eta  # for the markers
        wall = time.monotonic()
        if self._last_wall is not None:
            self._periods.append(wall - self._last_wall)
        self._last_wall = wall
        _, az, el, thrust = self._state
        t = stamp * 1e-9
        self._measure_rtf(t, wall)
        self._now = t
        first = self._last_stamp is None or stamp < self._last_stamp
        w = self._integral[1] if self._integral is not None else None
        (pose, vel, acc), actions = self.policy.step(Observation(
            t, eta, nu, thrust, az, el, wall=wall, rtf=self._rtf_value, integral=w))
        r_p = self.policy.config.tracking_point  # the body point the reference is for
        ref = cv.reference_msg(stamp + self.dt_ns, pose, vel, acc, r_p)
        if first:
            # Nothing was published one step ahead of the first step: it holds there too.
            self._sent = [cv.reference_msg(stamp, pose, np.zeros(6), np.zeros(6), r_p), ref]
            self.pub_ref.publish(self._sent[0])
        else:
            self._sent = [self._sent[-1], ref]
        self._last_stamp = stamp
        self.pub_ref.publish(ref)
        self._do(actions)
        self._inject_due(t)
        if t >= self._next_status and self.exit_code is None:
            self._next_status = t + 1.0 / self.p['status_rate_hz']
            self._publish_status()

    def _odd_stamp(self, stamp):
        """A step other than the mission's: warn, and refuse after three alike (True)."""
        step = stamp - self._last_stamp
        self._odd_steps = self._odd_steps + 1 if step == self._odd_step else 1
        self._odd_step = step
        if step > 0 and self._odd_steps >= 3:
            self._refuse(f'the simulator steps every {step * 1e-9:g} s but this mission runs '
                         f'at {1e9 / self.dt_ns:g} Hz (dt {self.dt_ns * 1e-9:g} s): make the '
                         'simulator\'s dt and control_rate_hz agree')
            return True
        self.get_logger().warn(
            f'odometry stamp {stamp * 1e-9:.4f} s does not follow '
            f'{self._last_stamp * 1e-9:.4f} s by the mission step {self.dt_ns * 1e-9} s '
            '(simulator dt or a reset?)', throttle_duration_sec=5.0)
        return False

    def _measure_rtf(self, t, wall):
        if self._rtf is None or t < self._rtf[0]:
            self._rtf = (t, wall)
            return
        dt_sim, dt_wall = t - self._rtf[0], wall - self._rtf[1]
        # The first figure after 0.25 s: the first task's look-ahead goes out at its start,
        # about a second into the loop, and its deadline is the flying task's wall time at
        # this rate (the default 1 would give a 30 s search for a 16 s transit at rate 5).
        if dt_wall >= (2.0 if self._rtf_measured else 0.25):
            self._rtf_value = dt_sim / dt_wall
            self._rtf = (t, wall)
            self._rtf_measured = True

    # -- actions -------------------------------------------------------------------
    def _do(self, actions):
        """Carry out the policy's actions, in order (controller changes merged)."""
        ctrl = {}
        for a in actions:
            if isinstance(a, SetCurrent):
                self._set_parameters(self.sim_params, [_double_array('current', a.planned)],
                                     'simulator current')
                ctrl['current'] = a.estimate
            elif isinstance(a, Apply):
                t = self.vehicle.thrusters
                az, el = t.clip_angles(a.config.azimuth, a.config.elevation)
                self.pub_setpoint.publish(cv.angle_setpoint_msg(self._last_stamp or 0,
                                                                self.names, az, el))
                ctrl.update(kp=a.config.kp, kd=a.config.kd, ki=a.config.ki,
                            tracking_point=a.config.tracking_point)
                self.get_logger().info(f'{a.task}: applying {a.config.name} '
                                       f'({a.source}{", live" if a.live else ""}): {a.why}')
                self._publish_status(f'{a.source}: applying {a.config.name}')
            elif isinstance(a, Ask):
                self._send(a.request)
            elif isinstance(a, Cancel):
                if self.cancel_client.service_is_ready():
                    self.cancel_client.call_async(Trigger.Request())
            elif isinstance(a, Started):
                self._started(a.record)
            elif isinstance(a, Note):
                # One call site per severity: rclpy raises (ValueError) when a site logs
                # at a second one, which lost the actions after the note.
                if a.level == 'info':
                    self.get_logger().info(a.text)
                elif a.level == 'warn':
                    self.get_logger().warn(a.text)
                else:
                    self.get_logger().error(a.text)
            elif isinstance(a, Finished):
                self._finished(a)
        if ctrl:
            self._set_parameters(self.ctrl_params, [_double_array(k, v)
                                                    for k, v in ctrl.items()],
                                 'controller gains, tracking point and current')
        for ev in self._new_events():
            self._publish_event(ev)

    def _new_events(self):
        seen, self._events_seen = self._events_seen, len(self.policy.events)
        return self.policy.events[seen:]

    def _started(self, rec):
        self.get_logger().info(
            f'task {rec.index + 1}/{len(self.policy.tasks)} {rec.name} started at '
            f't = {rec.t_start:.2f} s with {rec.config.name} ({rec.source}; '
            f'{rec.t_start - rec.t_change:.2f} s sim after '
            f'{"the mission start" if rec.index == 0 else "the previous task"}; angles within '
            f'{math.degrees(rec.angle_error):.3f} deg)')
        # The controller's integral of this step usually arrives after its odometry
        # (_on_integral), but under load it can come first: then it is the latest one (the
        # controller cannot take the next step before this odometry's reference went out).
        here = self._integral
        rec.w0 = [float(v) for v in here[1]] \
            if here is not None and here[0] == round(rec.t_start * 1e9) else None
        self._publish_status()

    def _finished(self, fin):
        periods = np.asarray(self._periods[1:] or [0.0]) * 1e3
        loop = (f'control period seen by the supervisor: mean {periods.mean():.2f} ms, p99 '
                f'{np.percentile(periods, 99):.2f} ms over {len(self._periods)} steps')
        for rec in self.policy.records:
            m = rec.metrics
            self.get_logger().info(f'{rec.name}: {m.steps}/{rec.steps} steps, rms '
                                   f'{m.rms:.4f} m, energy {m.energy:.1f} J, {rec.source} '
                                   f'{rec.config.name}')
        # One call site per severity: rclpy raises when a site logs at a second one.
        if fin.exit_status == 0:
            self.get_logger().info(f'{fin.message}; {loop}')
        elif fin.exit_status == 3:
            self.get_logger().warn(f'{fin.message}; {loop}')
        else:
            self.get_logger().error(f'{fin.message}; {loop}')
        self._write_results(fin, periods)
        self._publish_status(f'{fin.message}; {loop}', state=fin.verdict)
        self.exit_code = fin.exit_status

    def _refuse(self, message):
        """End before the mission starts: exit status 2, no results."""
        self.get_logger().error(message)
        self._publish_status(message, state='aborted')
        self.exit_code = 2

    def finish(self, executor):
        """Let the last messages go out before the node is destroyed."""
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

    # -- the optimizer -----------------------------------------------------------------
    def _servers(self):
        """The optimizer processes in the graph: the gids of their progress publishers.

        A killed process stays in the graph until its DDS lease runs out (20 s by
        default), beside the process that replaced it.
        """
        return {bytes(i.endpoint_gid)
                for i in self.get_publishers_info_by_topic(self._progress_topic)}

    def _send(self, req):
        if not self.client.service_is_ready():
            if not self._absent_said:
                self._absent_said = True
                self.get_logger().warn(
                    f'{self.resolve_service_name(self.client.srv_name)} not available: flying '
                    'the plan without refinements until it appears')
            self._do(self.policy.failed(req, 'the optimizer is not available',
                                        time.monotonic()))
            return
        self._absent_said = False
        msg = Reconfigure.Request()
        msg.task = cv.task_to_msg(req.task, TaskSpec)
        msg.current = cv.config_to_msg(req.baseline, PropulsionConfig)
        msg.vehicle = self.vehicle.name
        b = self.mission.budget
        msg.population, msg.generations = int(b.population), int(b.generations)
        msg.deadline, msg.seed = float(req.deadline), int(b.seed)
        msg.ensemble, msg.beta = int(self.p['ensemble']), float(self.p['beta'])
        msg.search_rate_hz = float(req.search_rate_hz)
        msg.hold_tracking_point = bool(req.hold_tracking_point)
        msg.priority = 1  # the mission's own: a user's search running is preempted
        if req.x0 is not None:
            msg.start_state = [float(v) for v in req.x0]
        cv.health_to_request(msg, req.health)
        now = time.monotonic()
        future = self.client.call_async(msg)
        self._request = {'req': req, 'future': future, 'sent': now, 'seen': now,
                         'servers': self._servers()}
        self.when_done(future, self._on_answer)
        self.get_logger().info(f'{req.task.name}: asking for a refinement of '
                               f'{req.baseline.name} ({req.kind}, deadline '
                               f'{req.deadline:.1f} s, search at {req.search_rate_hz:g} Hz, '
                               f'current {np.round(req.task.current, 3).tolist()} m/s)')

    def _on_answer(self, future):
        try:
            inflight = self._request
            if inflight is None or future is not inflight['future']:
                return  # given up on earlier
            self._request = None
            req = inflight['req']
            wall = time.monotonic()
            if future.cancelled():
                actions = self.policy.failed(req, 'the call was cancelled', wall)
            elif future.exception() is not None:
                actions = self.policy.failed(req, f'the call failed: {future.exception()}', wall)
            else:
                res = future.result()
                if not res.success:
                    actions = self.policy.failed(req, f'optimizer: {res.message}', wall)
                else:
                    actions = self._answered(req, res, wall)
            self._do(actions)
        except Exception as exc:  # noqa: BLE001 - a callback must never raise into the executor
            self.get_logger().error(f'optimizer answer not handled: {type(exc).__name__}: {exc}')

    def _answered(self, req, res, wall):
        try:
            config = cv.config_from_msg(res.chosen, self.vehicle, 'chosen')
        except ValueError as exc:
            return self.policy.failed(req, f'answer unusable: {exc}', wall)
        info = {'generations': res.generations_done, 'stopped_by': res.stopped_by,
                'evaluations': res.evaluations, 'wall_time': res.wall_time,
                'cached': res.cached, 'improved': res.improved,
                'baseline': cv.ensemble_from_msg(res.current_ensemble),
                'candidate': cv.ensemble_from_msg(res.candidate_ensemble),
                'baseline_nominal': cv.fitness_from_msg(res.current_fitness),
                'chosen_nominal': cv.fitness_from_msg(res.chosen_fitness)}
        answer = Answer(True, config if res.improved else req.baseline, res.message,
                        baseline_score=res.current_ensemble.objective,
                        refined_score=res.candidate_ensemble.objective, info=info)
        return self.policy.answered(req, answer, wall)

    def _watch_request(self, now):
        """Resend to a restarted optimizer; give up a request whose answer cannot come."""
        inflight = self._request
        if inflight is None:
            return
        req = inflight['req']
        servers = self._servers() if self.client.service_is_ready() else set()
        known = inflight['servers']  # the processes there when it was sent
        # A new optimizer process (the old one, killed, may linger in the graph until its
        # lease ends), or one back after the old one went away: the old one took the
        # request with it; it is sent again once the new one has settled in the graph.
        back = bool(servers) and bool((known and servers - known) or inflight.get('gone'))
        if back:
            since = inflight.setdefault('back_since', now)
            if now - since >= RESEND_SETTLE:
                self._request = None
                self._do(self.policy.resend(now))
                return
        else:
            inflight.pop('back_since', None)
        if servers and not back:
            inflight['seen'] = now
            inflight['servers'] = known or servers
        elif not servers and now - inflight['seen'] > GONE_AFTER and not inflight.get('gone'):
            inflight['gone'] = True
            self.get_logger().warn(f'{req.task.name}: the optimizer went away while refining; '
                                   'asking again as soon as it is back')
        if now - inflight['sent'] > req.deadline + self.p['optimizer_grace']:
            self._request = None
            self._do(self.policy.failed(req, f'no answer {self.p["optimizer_grace"]:g} s after '
                                        f'its {req.deadline:.1f} s deadline', now))

    # -- faults ----------------------------------------------------------------------
    def _inject_due(self, t):
        r = self.policy.record
        if r is None or self.policy.phase != 'run':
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
        detected = cv.time_to_ns(msg.header.stamp)
        steps = 0 if self._last_stamp is None else max(
            0, round((self._last_stamp - detected) / self.dt_ns))
        self._fault_log.append({'t': self._now, 'event': 'detected', 'fault': what,
                                't_detected': detected * 1e-9, 'steps_to_apply': steps})
        self.get_logger().error(f'thruster health changed ({what}): the allocator flies '
                                'without it; applying the plan\'s contingency')
        self._do(self.policy.fault(self._health, self._now, what, steps))

    # -- parameter changes on other nodes ----------------------------------------------
    def _set_parameters(self, client, params, what, since=None):
        if not client.service_is_ready():
            # At mission start the other nodes' parameter services may not be discovered
            # yet: retry from the wall timer until parameter_timeout, then refuse.
            since = time.monotonic() if since is None else since
            if time.monotonic() - since < self.p['parameter_timeout']:
                self.policy.pending += 1
                self._deferred.append((client, params, what, since))
                return
            srv = self.resolve_service_name(client.srv_name)
            self.policy.pending += 1  # counted, then refused at once
            self.policy.parameters_done(False, f'{what}: {srv} not available')
            self.get_logger().error(f'cannot set {what}: {srv} not available')
            return
        self.policy.pending += 1
        future = client.call_async(SetParametersAtomically.Request(parameters=params))
        item = [future, time.monotonic(), what]
        self._params.append(item)
        self.when_done(future, lambda f, e=item: self._on_params_done(f, e))

    def _on_params_done(self, future, item):
        try:
            if item not in self._params:
                return  # timed out already
            self._params.remove(item)
            exc = future.exception()
            if exc is not None:
                self.policy.parameters_done(False, f'{item[2]}: {exc}')
                return
            result = future.result().result
            self.policy.parameters_done(result.successful, f'{item[2]} refused: {result.reason}')
            if not result.successful:
                self.get_logger().error(f'{item[2]} refused: {result.reason}')
        except Exception as exc:  # noqa: BLE001 - a callback must never raise into the executor
            self.get_logger().error(f'parameter answer not handled: {type(exc).__name__}: {exc}')

    def _on_wall_timer(self):
        if self.exit_code is not None:
            return
        if self._gate is not None:
            self._gates_open()
        now = time.monotonic()
        deferred, self._deferred = self._deferred, []
        for client, params, what, since in deferred:
            self.policy.pending -= 1
            self._set_parameters(client, params, what, since)
        self._watch_request(now)
        for item in list(self._params):
            if now - item[1] > self.p['parameter_timeout']:
                self._params.remove(item)
                self.policy.parameters_done(False, f'{item[2]}: no answer after '
                                            f'{self.p["parameter_timeout"]} s')
                self.get_logger().error(f'{item[2]}: no answer after '
                                        f'{self.p["parameter_timeout"]} s')

    # -- markers ---------------------------------------------------------------------
    def _start_visualization(self, rate_hz):
        """The markers' publisher and wall-clock timer (none at 0 Hz)."""
        self._eta = None
        self._drawn = (None, None)  # (step, task index) last drawn
        self._structure = []  # Marker messages of the mission's structure
        self._ticks = 0
        self.pub_markers = self.create_publisher(MarkerArray, names.VISUALIZATION, VISUAL_QOS)
        self._vis_timer = self.rate_timer(None, rate_hz, self._on_visualization)

    def _on_visualization(self):
        if self._gate is not None or self._eta is None or not self._sent:
            return  # not started: the recorder may not listen yet
        stamp, index = self._last_stamp, self.policy.index
        if (stamp, index) == self._drawn:
            return
        structure = []
        if index != self._drawn[1] or not self._structure:
            self._structure = [markers.marker(s, stamp) for s in mission_shapes(
                self.policy.tasks, self.mission.turbine, index if index >= 0 else None)]
            self._ticks = 0
        if self._ticks % STRUCTURE_EVERY == 0:
            structure = self._structure
            for m in structure:
                m.header.stamp = cv.ns_to_time(stamp)
        self._ticks += 1
        self._drawn = (stamp, index)
        ref, _, _, r_p = cv.reference_from_msg(self._sent[-1])  # the point it names
        shapes = tracking_shapes(self._eta, self.policy.config.tracking_point if r_p is None
                                 else r_p, ref)
        task = self.policy.task
        label = (f'{task.name} ({index + 1}/{len(self.policy.tasks)}) {self.policy.state} '
                 f'{self.policy.task_time(self._now):.1f} s' if task else self.policy.state)
        shapes.append(Shape('status', 0, 'text', tuple(self._eta[:3] - [0.0, 0.0, 0.8]),
                            scale=(0.0, 0.0, 0.25), color=TEXT_COLOR, text=label))
        self.pub_markers.publish(MarkerArray(markers=structure + [
            markers.marker(s, stamp) for s in shapes]))

    # -- output --------------------------------------------------------------------
    def _publish_status(self, message='', state=None):
        msg = MissionStatus()
        msg.header.stamp = cv.ns_to_time(self._last_stamp or 0)
        msg.header.frame_id = cv.WORLD_FRAME
        msg.mission = self.mission.name
        msg.task_count = len(self.policy.tasks)
        msg.task_index = max(self.policy.index, 0)
        task = self.policy.task
        msg.task_name = task.name if task else ''
        msg.state = state or self.policy.state
        msg.task_time = float(self.policy.task_time(self._now))
        msg.tracking_error = float(self.policy.last_error)
        msg.configuration = self.policy.config.name
        msg.message = message
        self.pub_status.publish(msg)

    def _publish_event(self, ev):
        msg = ReconfigurationEvent()
        msg.header.stamp = cv.ns_to_time(self._last_stamp or 0)
        msg.header.frame_id = cv.WORLD_FRAME
        msg.task_name = ev.task
        msg.task_index = ev.task_index
        msg.trigger = ev.trigger
        msg.source = ev.source
        msg.success = ev.success
        msg.applied = ev.applied
        msg.message = ev.message
        msg.old_config = cv.config_to_msg(ev.old_config, PropulsionConfig)
        msg.new_config = cv.config_to_msg(ev.config or ev.old_config, PropulsionConfig)
        info = ev.info
        for key, src in (('predicted_old', 'baseline_nominal'),
                         ('predicted_new', 'chosen_nominal')):
            f = info.get(src)
            if f:
                setattr(msg, key, TaskFitness(
                    tracking_ise=f['ise'], tracking_rms=f['rms'], energy=f['energy'],
                    saturation=f['saturation'], objective=f['objective'],
                    diverged=f['diverged'], rms_origin=f['rms_origin'], rms_bow=f['rms_bow']))
        for key, src in (('predicted_old_ensemble', 'baseline'),
                         ('predicted_new_ensemble', 'candidate')):
            e = info.get(src)
            if e:
                setattr(msg, key, EnsembleFitness(**e))
        b, r = ev.baseline_score, ev.refined_score
        msg.baseline_objective = float(b) if math.isfinite(b) else math.nan
        msg.refined_objective = float(r) if math.isfinite(r) else math.nan
        msg.predicted_gain = float((b - r) / b) if math.isfinite(b) and math.isfinite(r) \
            and b > 0 else 0.0
        msg.latency = float(ev.latency) if math.isfinite(ev.latency) else 0.0
        msg.generations = int(info.get('generations', 0))
        msg.evaluations = int(info.get('evaluations', 0))
        msg.cached = bool(info.get('cached', False))
        msg.interruption = float(ev.interruption) if math.isfinite(ev.interruption) else 0.0
        msg.steps_to_apply = int(ev.steps_to_apply)
        self.pub_event.publish(msg)

    def _write_results(self, fin, periods):
        path = self.p['results_file']
        if not path:
            return
        out = {'mission': self.mission.name, 'mission_file': self.mission.source,
               'plan_file': self.plan.source, 'plan_key': self.plan.fingerprints['key'],
               'verdict': fin.verdict, 'reasons': list(fin.reasons),
               'exit_code': fin.exit_status, 'message': fin.message,
               'control_rate_hz': 1.0 / self.policy.tasks[0].dt,
               'search_rate_hz': self.mission.search_rate_hz,
               'supervisor_period_ms': {'mean': float(periods.mean()),
                                        'p99': float(np.percentile(periods, 99))},
               'current_offset': [float(v) for v in self.policy.estimator.offset],
               'tasks': [r.to_dict() for r in self.policy.records],
               'reconfigurations': [e.to_dict() for e in self.policy.events],
               'faults': self._fault_log,
               'health': self._health.to_dict(self.names)}
        write_atomic(path, json.dumps(out, indent=2))


def main(args=None):
    """Run the supervisor node; exit status 0 complete, 3 degraded, 1 failed, 2 refused."""
    return run(SupervisorNode, args, name=names.SUPERVISOR)


console = entry(main)

if __name__ == '__main__':
    console()
