"""Controller node: computed torque with integral action on the nominal model.

For every ``odom`` it waits for the ``reference`` of the same stamp (the
supervisor publishes each step's reference one step ahead) and for the
allocator's ``thruster_command`` of the previous step, computes the desired
body wrench with the same compiled law as the optimiser's rollout
(``kernels.computed_torque`` on the vehicle file's nominal model) and
publishes it on ``wrench_desired`` with the odometry's stamp, and its integral
acceleration w on ``control_integral`` (geometry_msgs/AccelStamped, world_ned).

Integral action, as in the rollout: w += K_i e dt after every step unless that
step's allocation saturated (a thrust command at its bound: conditional
integration, no windup), clamped to the vehicle file's ``integral_limit``. The
saturation of step k is read from the command of step k, so the controller
waits for it (at most ``command_wait`` s of wall time; then it integrates
without the flag and counts the miss). A restart of time (simulator reset)
clears w, and so does a new configuration (a change of ``kp``, ``kd``, ``ki``
or ``tracking_point``): what one configuration integrated against the wrench
it could not produce (four thrusters reach four of six directions) must not
push the next one off its start, and every candidate the optimiser scored
started from w = 0.

Gains ``kp``, ``kd``, ``ki`` (6 each, 1/s², 1/s, 1/s³), ``tracking_point`` (3,
m, body FRD) and the current estimate ``current`` (3, m/s, NED) are parameters,
changeable live; a change is blended linearly over ``blend_time`` s of sim time
from the values in effect, so the command has no jump when the supervisor
reconfigures. A reference that names its body point (the supervisor's do,
``conversions.BODY_POINT_JOINT``) sets the tracking point of its own step
instead: the supervisor moves a new point to the task's start on a smooth
transfer from where it is, so the switch is exact and without a jump.
"""

import time

import numpy as np
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_reconfig.core import defaults
from auv_reconfig.core.blend import LinearBlend
from auv_reconfig.core.configuration import GAIN_LIMITS, TRACKING_POINT_LIMIT, unstable_integral
from auv_reconfig.core.plant import ControlLaw
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare, resolve_path
from auv_reconfig.ros.qos import LOOP_QOS
from auv_reconfig.ros.runner import entry, run

MAX_PENDING = 64  # references kept waiting for their odometry

PARAMS = [
    Param('vehicle_file', defaults.VEHICLE, 'vehicle YAML (model of the law)',
          read_only=True),
    Param('kp', [0.4, 0.4, 0.4, 1.0, 1.0, 0.4], 'proportional gains per DOF (surge, sway, '
          'heave, roll, pitch, yaw), 1/s^2', size=6, lo=0.0, hi=GAIN_LIMITS['kp']),
    Param('kd', [1.3, 1.3, 1.3, 2.0, 2.0, 1.3], 'derivative gains per DOF, 1/s', size=6,
          lo=0.0, hi=GAIN_LIMITS['kd']),
    Param('ki', [0.0] * 6, 'integral gains per DOF, 1/s^3 (each below kp*kd, the stability '
          'limit); 0: the seed\'s PD computed torque', size=6, lo=0.0, hi=GAIN_LIMITS['ki']),
    Param('tracking_point', [0.0, 0.0, 0.0], 'body FRD point whose pose is regulated, m',
          size=3, lo=-TRACKING_POINT_LIMIT, hi=TRACKING_POINT_LIMIT),
    Param('current', [0.0, 0.0, 0.0], 'estimate of the ocean current, NED, m/s (the model '
          'terms use the relative velocity); the supervisor sets it per task', size=3,
          lo=-3.0, hi=3.0),
    Param('blend_time', 0.5, 'sim s over which a gain or tracking-point change is blended in',
          lo=0.0, hi=60.0),
    Param('command_wait', 0.2, 'wall s to wait for the previous step\'s thruster command '
          '(its saturation decides the integration) before going on without it', lo=0.001,
          hi=10.0),
]


class ControllerNode(SuiteNode):
    """Computed-torque controller with integral action (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.CONTROLLER, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change, check=self._check)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        t = self.vehicle.thrusters
        self.names = t.names
        self.u_min, self.u_max = t.u_min, t.u_max
        self.law = ControlLaw(self.vehicle)
        self.law(np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.ones(6),
                 np.ones(6), np.zeros(3))  # load the compiled law before the loop
        blend = float(p['blend_time'])
        self.gains = LinearBlend(np.r_[p['kp'], p['kd'], p['ki'], p['tracking_point'],
                                       p['current']], blend)
        self.command_wait = float(p['command_wait'])
        self._now = 0.0  # sim time of the last odometry, s
        self._refs = {}
        self._odom = None  # (stamp_ns, eta, nu, wall) waiting for its reference / command
        self._commands = {}  # stamp -> saturated, from thruster_command
        self._last = None  # (stamp, e, ki) of the last computed step, to integrate
        self.w = np.zeros(6)
        self.missed_commands = 0
        self.pub = self.create_publisher(WrenchStamped, names.WRENCH_DESIRED, LOOP_QOS)
        self.pub_integral = self.create_publisher(AccelStamped, names.CONTROL_INTEGRAL,
                                                  LOOP_QOS)
        self.create_subscription(Odometry, names.ODOM, self._on_odom, LOOP_QOS)
        self.create_subscription(MultiDOFJointTrajectory, names.REFERENCE, self._on_reference,
                                 LOOP_QOS)
        self.create_subscription(JointState, names.THRUSTER_COMMAND, self._on_command,
                                 LOOP_QOS)
        self.create_timer(0.02, self._on_wait_timer,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'computed torque for {self.vehicle.name}: kp {p["kp"]}, kd '
                               f'{p["kd"]}, ki {p["ki"]}, tracking point {p["tracking_point"]},'
                               f' blend {blend} s')

    # -- parameters ------------------------------------------------------------------
    def _merged(self, new):
        target = self.gains.target if hasattr(self, 'gains') else None
        out = {}
        for name, sl in (('kp', slice(0, 6)), ('kd', slice(6, 12)), ('ki', slice(12, 18))):
            out[name] = np.asarray(new[name] if name in new else target[sl], dtype=float)
        return out

    def _check(self, new):
        g = self._merged(new)
        unstable = unstable_integral(g['kp'], g['kd'], g['ki'])
        return None if unstable is None else f'ki[{unstable[0]}]: {unstable[1]}'


    def _on_change(self, new):
        target = self.gains.target
        for name, sl in (('kp', slice(0, 6)), ('kd', slice(6, 12)), ('ki', slice(12, 18)),
                         ('tracking_point', slice(18, 21)), ('current', slice(21, 24))):
            if name in new:
                target[sl] = new[name]
        if 'blend_time' in new:
            self.gains.duration = float(new['blend_time'])
        if 'command_wait' in new:
            self.command_wait = float(new['command_wait'])
        self.gains.set(target, self._now)
        if any(name in new for name in ('kp', 'kd', 'ki', 'tracking_point')):
            self.w[:] = 0.0
        self.get_logger().info(f'new kp, kd, ki, tracking point, current '
                               f'{np.round(target, 4).tolist()}, '
                               f'blended over {self.gains.duration} s from t = {self._now:.2f} s')

    # -- inputs ----------------------------------------------------------------------
    def _on_reference(self, msg):
        try:
            ref = cv.reference_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignored reference: {exc}', throttle_duration_sec=5.0)
            return
        stamp = cv.time_to_ns(msg.header.stamp)
        self._refs[stamp] = ref
        if len(self._refs) > MAX_PENDING:
            del self._refs[min(self._refs)]
        self._try_compute()

    def _on_command(self, msg):
        try:
            u = cv.thrust_from_joint_state(msg, self.names, 'thruster_command')
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster command: {exc}', throttle_duration_sec=5.0)
            return
        # A command at a thrust bound is what the allocator calls saturated.
        self._commands[cv.time_to_ns(msg.header.stamp)] = bool(
            np.any(u >= self.u_max) or np.any(u <= self.u_min))
        if len(self._commands) > MAX_PENDING:
            del self._commands[min(self._commands)]
        self._try_compute()

    def _on_odom(self, msg):
        try:
            eta, nu = cv.state_from_odometry(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignored odometry: {exc}', throttle_duration_sec=5.0)
            return
        stamp = cv.time_to_ns(msg.header.stamp)
        if stamp * 1e-9 < self._now or (self._last is not None and stamp <= self._last[0]):
            # The simulator was reset (time restarted) or offers a step again.
            if stamp * 1e-9 < self._now:
                self._refs.clear()
                self._commands.clear()
                self.gains.set(self.gains.target, 0.0)
                self.w[:] = 0.0
                self._last = None
        self._odom = (stamp, eta, nu, time.monotonic())
        self._now = stamp * 1e-9
        for old in [s for s in self._refs if s < stamp]:
            del self._refs[old]
        self._try_compute()

    def _on_wait_timer(self):
        if self._odom is not None and self._last is not None and \
                time.monotonic() - self._odom[3] > self.command_wait:
            self._try_compute(give_up=True)

    # -- the law -----------------------------------------------------------------------
    def _try_compute(self, give_up=False):
        if self._odom is None:
            return
        stamp, eta, nu, _ = self._odom
        if stamp not in self._refs:
            return
        if self._last is not None and self._last[0] < stamp:
            prev = self._last[0]
            saturated = self._commands.get(prev)
            if saturated is None:
                if not give_up:
                    return
                self.missed_commands += 1
                saturated = False
                self.get_logger().warn(f'no thruster command for t = {prev * 1e-9:.3f} s after '
                                       f'{self.command_wait} s: integrating without its '
                                       f'saturation ({self.missed_commands} so far)',
                                       throttle_duration_sec=5.0)
            _, e_prev, ki_prev = self._last
            self.w = self.law.integrate(self.w, e_prev, ki_prev, (stamp - prev) * 1e-9,
                                        saturated)
        ref_p, ref_v, ref_a, r_ref = self._refs.pop(stamp)
        g = self.gains.value(stamp * 1e-9)
        # The reference names the body point it is for: switched at its own step, exactly.
        r_p = g[18:21] if r_ref is None else r_ref
        tau_d, e = self.law(eta, nu, ref_p, ref_v, ref_a, g[0:6], g[6:12], r_p, g[21:24],
                            self.w)
        self._odom = None
        self._last = (stamp, e, g[12:18].copy())
        for old in [s for s in self._commands if s < stamp]:
            del self._commands[old]
        self.pub.publish(cv.wrench_msg(stamp, tau_d))
        self.pub_integral.publish(cv.accel_msg(stamp, self.w))


def main(args=None):
    """Run the controller node."""
    return run(ControllerNode, args, name=names.CONTROLLER)


console = entry(main)

if __name__ == '__main__':
    console()
