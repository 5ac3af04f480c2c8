"""Allocator node: desired body wrench -> thruster commands for the current thruster angles.

It follows the measured thruster orientation on ``/auv/thruster_state`` and
rebuilds B(α, β) and its allocation matrices (``core.allocation.Allocator``)
whenever the angles change by more than ``angle_epsilon``. Each
``/auv/wrench_desired`` is allocated with the angles of the same control step
(matched by stamp; the simulator publishes the state before the odometry the
wrench came from) and answered with ``/auv/thruster_command``
(``<thruster>_propeller`` efforts, N), ``/auv/wrench_achieved`` (B u) and
``/auv/allocation_saturated``, all with the wrench's stamp.
"""

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from auv_reconfig.core.allocation import Allocator
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import names
from auv_reconfig.ros.params import Param, declare, resolve_path
from auv_reconfig.ros.qos import LOOP_QOS
from auv_reconfig.ros.runner import run

PARAMS = [
    Param('vehicle_file', 'config/vehicles/rsm.yaml', 'vehicle YAML (thruster layout, '
          'limits, allocation weights)', read_only=True),
    Param('angle_epsilon', 1e-9, 'rad: an angle change above this rebuilds B', lo=0.0,
          hi=0.1),
]


class AllocatorNode(Node):
    """Thrust allocation following the measured thruster angles (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('allocator', **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        self.names = self.vehicle.thrusters.names
        base = self.vehicle.baseline_configuration
        self.allocator = Allocator(self.vehicle.thrusters, self.vehicle.allocation_weights,
                                   base.azimuth, base.elevation)
        self.allocator.solve(np.zeros(6))  # load the compiled solver before the loop
        self.epsilon = float(p['angle_epsilon'])
        self.rebuilds = 0
        self._state_stamp = -1
        self._wrench = None  # (stamp, tau) waiting for the thruster state of its step
        self.pub_cmd = self.create_publisher(JointState, names.THRUSTER_COMMAND, LOOP_QOS)
        self.pub_achieved = self.create_publisher(WrenchStamped, names.WRENCH_ACHIEVED,
                                                  LOOP_QOS)
        self.pub_sat = self.create_publisher(Bool, names.ALLOCATION_SATURATED, LOOP_QOS)
        self.create_subscription(JointState, names.THRUSTER_STATE, self._on_state, LOOP_QOS)
        self.create_subscription(WrenchStamped, names.WRENCH_DESIRED, self._on_wrench,
                                 LOOP_QOS)
        self.get_logger().info(f'allocating for {self.vehicle.name} ({len(self.names)} '
                               'thrusters), following /auv/thruster_state')

    def _on_change(self, new):
        if 'angle_epsilon' in new:
            self.epsilon = float(new['angle_epsilon'])
        return None

    def _on_state(self, msg):
        try:
            az, el = cv.angles_from_joint_state(msg, self.names)
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster state: {exc}', throttle_duration_sec=5.0)
            return
        a = self.allocator
        if (np.max(np.abs(az - a.azimuth)) > self.epsilon
                or np.max(np.abs(el - a.elevation)) > self.epsilon):
            a.set_angles(az, el)
            self.rebuilds += 1
        self._state_stamp = cv.time_to_ns(msg.header.stamp)
        if self._wrench is not None and self._wrench[0] <= self._state_stamp:
            self._allocate()

    def _on_wrench(self, msg):
        try:
            tau = cv.wrench_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignored desired wrench: {exc}', throttle_duration_sec=5.0)
            return
        stamp = cv.time_to_ns(msg.header.stamp)
        self._wrench = (stamp, tau)
        if stamp <= self._state_stamp:
            self._allocate()

    def _allocate(self):
        stamp, tau = self._wrench
        self._wrench = None
        result = self.allocator.solve(tau)
        self.pub_cmd.publish(cv.thrust_command_msg(stamp, self.names, result.thrust))
        self.pub_achieved.publish(cv.wrench_msg(stamp, result.achieved))
        self.pub_sat.publish(Bool(data=result.saturated))


def main(args=None):
    """Run the allocator node."""
    return run(AllocatorNode, args, name='allocator')


if __name__ == '__main__':
    raise SystemExit(main())
