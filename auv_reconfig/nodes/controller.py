"""Controller node: computed torque at the tracking point (``kernels.computed_torque``).

For every ``/auv/odom`` it waits for the ``/auv/reference`` of the same stamp
(the supervisor publishes each step's reference one step ahead), computes the
desired body wrench with the same compiled law as the optimiser's rollout and
publishes it on ``/auv/wrench_desired`` with the odometry's stamp.

Gains ``kp``, ``kd`` (6 each, 1/s² and 1/s), ``tracking_point`` (3, m, body
FRD) and the current estimate ``current`` (3, m/s, NED; the law's model terms
use the relative velocity, as the rollout's do) are parameters, changeable
live. A change is blended linearly over ``blend_time`` s of sim time from the
values in effect, so the command has no jump when the supervisor reconfigures.
"""

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_reconfig.core.blend import LinearBlend
from auv_reconfig.core.plant import ControlLaw
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import names
from auv_reconfig.ros.params import Param, declare, resolve_path
from auv_reconfig.ros.qos import LOOP_QOS
from auv_reconfig.ros.runner import run

MAX_PENDING = 64  # references kept waiting for their odometry

PARAMS = [
    Param('vehicle_file', 'config/vehicles/rsm.yaml', 'vehicle YAML (model of the law)',
          read_only=True),
    Param('kp', [0.4, 0.4, 0.4, 1.0, 1.0, 0.4], 'proportional gains per DOF (surge, sway, '
          'heave, roll, pitch, yaw), 1/s^2', size=6, lo=0.0, hi=100.0),
    Param('kd', [1.3, 1.3, 1.3, 2.0, 2.0, 1.3], 'derivative gains per DOF, 1/s', size=6,
          lo=0.0, hi=100.0),
    Param('tracking_point', [0.0, 0.0, 0.0], 'body FRD point whose pose is regulated, m',
          size=3, lo=-10.0, hi=10.0),
    Param('current', [0.0, 0.0, 0.0], 'estimate of the ocean current, NED, m/s (the model '
          'terms use the relative velocity); the supervisor sets it per task', size=3,
          lo=-3.0, hi=3.0),
    Param('blend_time', 1.0, 'sim s over which a gain or tracking-point change is blended in',
          lo=0.0, hi=60.0),
]


class ControllerNode(Node):
    """Computed-torque controller (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        self.law = ControlLaw(self.vehicle)
        self.law(np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.ones(6),
                 np.ones(6), np.zeros(3))  # load the compiled law before the loop
        blend = float(p['blend_time'])
        self.gains = LinearBlend(np.r_[p['kp'], p['kd'], p['tracking_point'], p['current']],
                                 blend)
        self._now = 0.0  # sim time of the last odometry, s
        self._refs = {}
        self._odom = None  # (stamp_ns, eta, nu) waiting for its reference
        self.pub = self.create_publisher(WrenchStamped, names.WRENCH_DESIRED, LOOP_QOS)
        self.create_subscription(Odometry, names.ODOM, self._on_odom, LOOP_QOS)
        self.create_subscription(MultiDOFJointTrajectory, names.REFERENCE, self._on_reference,
                                 LOOP_QOS)
        self.get_logger().info(f'computed torque for {self.vehicle.name}: kp {p["kp"]}, kd '
                               f'{p["kd"]}, tracking point {p["tracking_point"]}, blend {blend} s')

    def _on_change(self, new):
        target = self.gains.target
        for name, sl in (('kp', slice(0, 6)), ('kd', slice(6, 12)),
                         ('tracking_point', slice(12, 15)), ('current', slice(15, 18))):
            if name in new:
                target[sl] = new[name]
        if 'blend_time' in new:
            self.gains.duration = float(new['blend_time'])
        self.gains.set(target, self._now)
        self.get_logger().info(f'new kp, kd, tracking point, current '
                               f'{np.round(target, 4).tolist()}, '
                               f'blended over {self.gains.duration} s from t = {self._now:.2f} s')
        return None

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
        if self._odom is not None and self._odom[0] == stamp:
            self._compute()

    def _on_odom(self, msg):
        try:
            eta, nu = cv.state_from_odometry(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignored odometry: {exc}', throttle_duration_sec=5.0)
            return
        stamp = cv.time_to_ns(msg.header.stamp)
        if stamp * 1e-9 < self._now:
            self._refs.clear()  # the simulator was reset: time restarted
            self.gains.set(self.gains.target, 0.0)
        self._odom = (stamp, eta, nu)
        self._now = stamp * 1e-9
        for old in [s for s in self._refs if s < stamp]:
            del self._refs[old]
        if stamp in self._refs:
            self._compute()

    def _compute(self):
        stamp, eta, nu = self._odom
        ref_p, ref_v, ref_a = self._refs.pop(stamp)
        g = self.gains.value(stamp * 1e-9)
        tau_d, _ = self.law(eta, nu, ref_p, ref_v, ref_a, g[0:6], g[6:12], g[12:15],
                            g[15:18])
        self._odom = None
        self.pub.publish(cv.wrench_msg(stamp, tau_d))


def main(args=None):
    """Run the controller node."""
    return run(ControllerNode, args, name='controller')


if __name__ == '__main__':
    raise SystemExit(main())
