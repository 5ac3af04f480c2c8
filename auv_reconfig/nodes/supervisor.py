"""Supervisor node: runs the mission — reference, reconfiguration at every task change, status.

It loads the mission YAML (``mission_file``) and, driven by ``/auv/odom``,
publishes on ``/auv/reference`` the reference of the next control step (one
step ahead, stamped t_{k+1}, so the lockstep loop never waits for it). The
mission logic is ``auv_reconfig.ros.sequencer.MissionSequencer``; this node
does its I/O:

* at each task change (the first at mission start) it holds station and calls
  ``/optimizer/reconfigure`` asynchronously (never blocking the executor), with
  ``optimizer_timeout`` s of wall time; if the optimizer is absent (not there
  within ``optimizer_wait`` s), refuses, fails or times out, it goes on with the
  current configuration and says so (log + ReconfigurationEvent success=false);
* it applies a configuration as thruster-angle setpoints (``/auv/thruster_setpoint``,
  latched) and controller parameters (async ``/controller/set_parameters_atomically``), sets
  the task's ocean current on the simulator and the controller's estimate, and
  starts the task once the servos reached the angles and the vehicle settled;
* it publishes ``/auv/mission_status`` at ``status_rate_hz`` (sim time) and on
  every change, and one ``/auv/reconfiguration`` event per task change;
* when the last task ends it writes ``results_file`` (JSON, per task: chosen
  configuration, tracking RMS, energy, initial state, latencies) and exits with
  status 0 (1 when the mission was aborted).
"""

import json
import math
import time
from pathlib import Path

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_reconfig.core.configuration import resolve_configuration
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.sequencer import MissionSequencer, mission_tasks
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import names
from auv_reconfig.ros.params import Param, declare, resolve_path
from auv_reconfig.ros.qos import LATCHED_QOS, LOOP_QOS, STATUS_QOS
from auv_reconfig.ros.runner import run
from auv_reconfig_interfaces.msg import (
    MissionStatus,
    PropulsionConfig,
    ReconfigurationEvent,
    TaskFitness,
    TaskSpec,
)
from auv_reconfig_interfaces.srv import Reconfigure


def _node_name(value):
    parts = str(value).strip('/').split('/')
    if not value or not all(p and (p[0].isalpha() or p[0] == '_')
                            and all(c.isalnum() or c == '_' for c in p) for p in parts):
        return f'must be a node name (letters, digits, _; / between namespaces), got {value!r}'
    return None


PARAMS = [
    Param('mission_file', '', 'mission YAML (absolute, or relative to the cwd or the package '
          'share dir)', read_only=True),
    Param('initial_configuration', '', 'configuration flown before the first answer: a '
          'name in the vehicle file, a configuration YAML (auv-reconfig optimize writes '
          'one), or empty for the baseline', read_only=True),
    Param('control_rate_hz', 0.0, 'control rate of every task, Hz (0: the mission file\'s); '
          'must match the simulator\'s 1/dt', lo=0.0, hi=1000.0, read_only=True),
    Param('task_count', 0, 'run only the first N tasks (0: all)', lo=0, hi=1000,
          read_only=True),
    Param('optimizer_wait', 60.0, 'wall s to wait for /optimizer/reconfigure to appear '
          'before going on without it', lo=0.0, hi=3600.0),
    Param('optimizer_timeout', 60.0, 'wall s to wait for an optimizer answer', lo=0.1,
          hi=3600.0),
    Param('parameter_timeout', 10.0, 'wall s to wait for a set_parameters answer', lo=0.1,
          hi=600.0),
    Param('settle_time', 3.0, 'sim s to hold after a configuration is applied (>= the '
          'controller blend_time)', lo=0.0, hi=600.0),
    Param('start_tolerance', 0.05, 'm: the tracking point must be this close to the task '
          'start before it starts', lo=0.0, hi=10.0),
    Param('settle_speed', 0.003, 'm/s: the vehicle counts as at rest below this speed',
          lo=0.0, hi=10.0),
    Param('settle_rate', 0.003, 'rad/s: ... and below this angular rate', lo=0.0, hi=10.0),
    Param('settle_timeout', 30.0, 'sim s after which the task starts even if not settled',
          lo=0.0, hi=3600.0),
    Param('angle_tolerance_deg', 0.2, 'deg: thruster angles count as reached within this',
          lo=1e-4, hi=45.0),
    Param('status_rate_hz', 2.0, 'mission status rate, Hz of sim time', lo=0.01, hi=100.0),
    Param('abort_error', 20.0, 'm: tracking error that aborts the mission', lo=0.1,
          hi=1000.0),
    Param('results_file', '', 'JSON file for the per-task results (empty: none)'),
    Param('optimizer_node', names.OPTIMIZER, 'node name (relative to this namespace) of the '
          'optimizer whose ~/reconfigure this supervisor calls', read_only=True,
          check=_node_name),
    Param('controller_node', names.CONTROLLER, 'node name of the controller whose gains this '
          'supervisor sets', read_only=True, check=_node_name),
    Param('simulator_node', names.SIMULATOR, 'node name of the simulator whose current this '
          'supervisor sets', read_only=True, check=_node_name),
]


def _double_array(name, values):
    return Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v)
                                                                       for v in values]))


class SupervisorNode(Node):
    """Mission supervisor (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('supervisor', **kwargs)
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
        self.seq = MissionSequencer(self.vehicle, tasks, start,
                                    settle_time=p['settle_time'],
                                    start_tolerance=p['start_tolerance'],
                                    settle_timeout=p['settle_timeout'],
                                    settle_speed=p['settle_speed'],
                                    settle_rate=p['settle_rate'],
                                    angle_tolerance=math.radians(p['angle_tolerance_deg']))
        self.exit_code = None
        self._last_stamp = None
        self._sent = []  # reference messages of the current and the next step
        self._state = None  # (stamp, azimuth, elevation, thrust) of the latest thruster state
        self._request = None  # (future, wall sent) of the optimizer call in flight
        self._waiting_since = None  # wall time the optimizer wait began
        self._params = []  # [(future, wall sent, what)]
        self._deferred = []  # parameter changes waiting for their service to appear
        self._next_status = 0.0
        self._periods = []
        self._last_wall = None
        self._now = 0.0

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
        # Atomically: a configuration is applied whole or not at all.
        self.ctrl_params = self.create_client(
            SetParametersAtomically, names.private(p['controller_node'],
                                                   'set_parameters_atomically'))
        self.sim_params = self.create_client(
            SetParametersAtomically, names.private(p['simulator_node'],
                                                   'set_parameters_atomically'))
        self.create_subscription(JointState, names.THRUSTER_STATE, self._on_state, LOOP_QOS)
        self.create_subscription(Odometry, names.ODOM, self._on_odom, LOOP_QOS)
        self.create_timer(0.1, self._on_wall_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'mission {self.mission.name}: {len(tasks)} tasks '
            f'({", ".join(t.name for t in tasks)}) at {1.0 / tasks[0].dt:g} Hz, vehicle '
            f'{self.vehicle.name}; waiting for odometry')
        self._publish_status('waiting for the simulator')

    def _on_change(self, new):
        for key in ('optimizer_wait', 'optimizer_timeout', 'parameter_timeout',
                    'status_rate_hz', 'abort_error'):
            if key in new:
                self.p[key] = new[key]
        for key in ('settle_time', 'start_tolerance', 'settle_timeout', 'settle_speed',
                    'settle_rate'):
            if key in new:
                setattr(self.seq, key, float(new[key]))
        if 'angle_tolerance_deg' in new:
            self.seq.angle_tolerance = math.radians(new['angle_tolerance_deg'])
        return None

    # -- loop ----------------------------------------------------------------------
    def _on_state(self, msg):
        try:
            az, el = cv.angles_from_joint_state(msg, self.names)
            thrust = cv.thrust_from_joint_state(msg, self.names)
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster state: {exc}', throttle_duration_sec=5.0)
            return
        self._state = (cv.time_to_ns(msg.header.stamp), az, el, thrust)

    def _on_odom(self, msg):
        if self.exit_code is not None:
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
        self._now = t
        first = self._last_stamp is None or stamp < self._last_stamp
        (pose, vel, acc), actions = self.seq.step(t, eta, nu, thrust, az, el, wall)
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
        if self.seq.last_error > self.p['abort_error'] and self.seq.phase != 'done':
            self._finish(1, f'aborted: tracking error {self.seq.last_error:.2f} m exceeds '
                         f'abort_error {self.p["abort_error"]} m')
            return
        if t >= self._next_status:
            self._next_status = t + 1.0 / self.p['status_rate_hz']
            self._publish_status()

    # -- actions -------------------------------------------------------------------
    def _do_request(self, task):
        rec = self.seq.record
        self.get_logger().info(f'task {rec.index + 1}/{len(self.seq.tasks)} {task.name}: '
                               'holding station, asking the optimizer')
        self._set_parameters(self.sim_params, [_double_array('current', task.current)],
                             'simulator current')
        self._set_parameters(self.ctrl_params, [_double_array('current', task.current)],
                             'controller current estimate')
        self._waiting_since = time.monotonic()
        self._try_send()
        self._publish_status('reconfiguring: waiting for the optimizer')

    def _try_send(self):
        """Send the pending request once the service is there (called from the timers too)."""
        if self._waiting_since is None or not self.client.service_is_ready():
            return
        task = self.seq.task
        b = self.mission.budget
        req = Reconfigure.Request()
        req.task = cv.task_to_msg(task, TaskSpec)
        req.current = cv.config_to_msg(self.seq.config, PropulsionConfig)
        req.vehicle = self.vehicle.name
        req.population, req.generations = int(b.population), int(b.generations)
        req.deadline, req.seed = float(b.deadline), int(b.seed)
        self._waiting_since = None
        sent = time.monotonic()
        self.seq.record.wall_request = sent
        future = self.client.call_async(req)
        self._request = (future, sent)
        future.add_done_callback(self._on_answer)

    def _on_answer(self, future):
        if self._request is None or future is not self._request[0]:
            return  # timed out earlier
        self._request = None
        if future.cancelled():
            return
        exc = future.exception()
        if exc is not None:
            self._answer(False, None, f'optimizer call failed: {exc}')
            return
        res = future.result()
        if not res.success:
            self._answer(False, None, f'optimizer refused: {res.message}')
            return
        try:
            config = cv.config_from_msg(res.chosen, self.vehicle, 'chosen')
        except ValueError as exc:
            self._answer(False, None, f'optimizer answer unusable: {exc}')
            return
        old, new = res.current_fitness.objective, res.chosen_fitness.objective
        info = {'predicted_old': cv.fitness_from_msg(res.current_fitness),
                'predicted_new': cv.fitness_from_msg(res.chosen_fitness),
                'predicted_gain': (old - new) / old if old > 0 else 0.0,
                'generations': res.generations_done, 'evaluations': res.evaluations,
                'wall_time': res.wall_time, 'cached': res.cached}
        self._answer(True, config, res.message, info)

    def _answer(self, success, config, message, info=None):
        rec = self.seq.record
        wall = time.monotonic()
        action = self.seq.answer(success, config, message, wall, info, t=self._now)
        if action is None:
            return
        if success:
            self.get_logger().info(f'{rec.name}: applying {config.name} '
                                   f'(answer after {rec.latency:.2f} s): {message}')
        else:
            self.get_logger().warn(f'{rec.name}: {message}; going on with the current '
                                   f'configuration {self.seq.config.name}')
        self._do_apply(action[1])

    def _do_apply(self, config):
        t = self.vehicle.thrusters
        az, el = t.clip_angles(config.azimuth, config.elevation)
        self.pub_setpoint.publish(cv.angle_setpoint_msg(self._last_stamp or 0, self.names,
                                                        az, el))
        self._set_parameters(self.ctrl_params, [
            _double_array('kp', config.kp), _double_array('kd', config.kd),
            _double_array('tracking_point', config.tracking_point)], 'controller gains')
        self._publish_status(f'reconfiguring: applying {config.name}')

    def _do_started(self, rec):
        self.get_logger().info(
            f'task {rec.index + 1}/{len(self.seq.tasks)} {rec.name} started at '
            f't = {rec.t_start:.2f} s with {rec.config.name} (reconfiguration took '
            f'{rec.t_start - rec.t_change:.2f} s sim, {rec.wall_start - rec.wall_request:.2f} '
            f's wall; angles within {math.degrees(rec.angle_error):.3f} deg)')
        self._publish_event(rec)
        self._publish_status()

    def _do_done(self, _):
        for rec in self.seq.records:
            m = rec.metrics
            self.get_logger().info(f'{rec.name}: {m.steps}/{rec.steps} steps, rms '
                                   f'{m.rms:.4f} m, energy {m.energy:.1f} J, config '
                                   f'{rec.config.name}')
        self._finish(0, 'mission complete')

    def _finish(self, code, message):
        self.seq.phase = 'done' if code == 0 else 'aborted'
        periods = np.asarray(self._periods[1:] or [0.0]) * 1e3
        loop = (f'control period seen by the supervisor: mean {periods.mean():.2f} ms, p99 '
                f'{np.percentile(periods, 99):.2f} ms over {len(self._periods)} steps')
        self.get_logger().info(f'{message}; {loop}')
        self._write_results(code, message, periods)
        self._publish_status(f'{message}; {loop}', state='done' if code == 0 else 'aborted')
        self.exit_code = code

    def finish(self, executor):
        """Let the last messages go out before the node is destroyed."""
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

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
            self.seq.refused(f'{what}: {client.srv_name} not available')
            self.get_logger().error(f'cannot set {what}: {client.srv_name} not available')
            return
        self.seq.pending += 1
        future = client.call_async(SetParametersAtomically.Request(parameters=params))
        entry = [future, time.monotonic(), what]
        self._params.append(entry)
        future.add_done_callback(lambda f, e=entry: self._on_params_done(f, e))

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
        now = time.monotonic()
        deferred, self._deferred = self._deferred, []
        for client, params, what, since in deferred:
            self.seq.pending -= 1
            self._set_parameters(client, params, what, since)
        if self._waiting_since is not None:
            self._try_send()
            if self._waiting_since is not None and now - self._waiting_since > \
                    self.p['optimizer_wait']:
                self._waiting_since = None
                self._answer(False, None, 'optimizer absent: /optimizer/reconfigure not '
                             f'available after {self.p["optimizer_wait"]:g} s')
        if self._request is not None and now - self._request[1] > self.p['optimizer_timeout']:
            future, _ = self._request
            self._request = None
            self.client.remove_pending_request(future)
            self._answer(False, None,
                         f'optimizer timed out after {self.p["optimizer_timeout"]:g} s')
        for entry in list(self._params):
            if now - entry[1] > self.p['parameter_timeout']:
                self._params.remove(entry)
                self.seq.pending -= 1
                self.seq.refused(f'{entry[2]}: no answer after {self.p["parameter_timeout"]} s')
                self.get_logger().error(f'{entry[2]}: no answer after '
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

    def _publish_event(self, rec):
        msg = ReconfigurationEvent()
        msg.header.stamp = cv.ns_to_time(self._last_stamp or 0)
        msg.header.frame_id = cv.WORLD_FRAME
        msg.task_name = rec.name
        msg.task_index = rec.index
        msg.success = rec.success
        msg.applied = rec.applied
        msg.message = rec.message
        msg.old_config = cv.config_to_msg(rec.old_config, PropulsionConfig)
        msg.new_config = cv.config_to_msg(rec.config, PropulsionConfig)
        info = rec.info
        for key, field in (('predicted_old', 'predicted_old'), ('predicted_new',
                                                                 'predicted_new')):
            f = info.get(key)
            if f:
                fit = TaskFitness(tracking_ise=f['ise'], tracking_rms=f['rms'],
                                  energy=f['energy'], saturation=f['saturation'],
                                  objective=f['objective'], diverged=f['diverged'])
                setattr(msg, field, fit)
        msg.predicted_gain = float(info.get('predicted_gain', 0.0))
        msg.latency = float(rec.latency) if math.isfinite(rec.latency) else 0.0
        msg.generations = int(info.get('generations', 0))
        msg.evaluations = int(info.get('evaluations', 0))
        msg.cached = bool(info.get('cached', False))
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
               'tasks': [r.to_dict() for r in self.seq.records]}
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=2))


def main(args=None):
    """Run the supervisor node; exit status 0 when the mission completed."""
    return run(SupervisorNode, args, name='supervisor')


if __name__ == '__main__':
    raise SystemExit(main())
