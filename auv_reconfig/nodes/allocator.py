"""Allocator node: desired body wrench -> thruster commands, and thruster health.

It follows the measured thruster orientation on ``thruster_state`` and rebuilds
B(α, β) and its allocation matrices (``core.allocation.Allocator``) whenever the
angles change by more than ``angle_epsilon``. Each ``wrench_desired`` is
allocated with the angles of the same control step (matched by stamp; the
simulator publishes the state before the odometry the wrench came from) and
answered with ``thruster_command`` (``<thruster>_propeller`` efforts, N),
``wrench_achieved`` (B u) and ``allocation_saturated``, all with the wrench's
stamp.

Thruster health (``core.faults.FaultDetector``): every thruster state is
checked against what was commanded (measured vs expected thrust under the
first-order lag, measured angle vs the servo model toward the
``thruster_setpoint``). A thruster declared dead or degraded is re-allocated
around in the same control step (its column of B scaled by its remaining
efficiency); a stuck servo needs nothing more, since B follows the measured
angles. Each detection goes out on ``faults`` (source "detected") and the
health of every thruster on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray,
one status per thruster: OK, WARN degraded, ERROR dead or stuck) at 1 Hz and
on every change.
"""

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from auv_reconfig.core import defaults
from auv_reconfig.core.allocation import Allocator
from auv_reconfig.core.faults import FaultDetector, ThrusterHealth
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare, resolve_path
from auv_reconfig.ros.qos import LATCHED_QOS, LOOP_QOS, STATUS_QOS
from auv_reconfig.ros.runner import entry, run
from auv_reconfig_interfaces.msg import FaultEvent

PARAMS = [
    Param('vehicle_file', defaults.VEHICLE, 'vehicle YAML (thruster layout, '
          'limits, allocation weights)', read_only=True),
    Param('angle_epsilon', 1e-9, 'rad: an angle change above this rebuilds B', lo=0.0,
          hi=0.1),
    Param('fault_detection', True, 'watch commanded vs measured thrust and angle, drop or '
          'derate a thruster declared failed', read_only=True),
    Param('detection_window', 10, 'control steps of thrust history the efficiency estimate '
          'uses (a dead thruster under a steady command is declared within this many)', lo=2,
          hi=1000, read_only=True),
    Param('efficiency_threshold', 0.7, 'a thruster whose estimated efficiency falls below '
          'this is declared degraded (dead below 0.1)', lo=0.15, hi=0.95, read_only=True),
]


class AllocatorNode(SuiteNode):
    """Thrust allocation following the measured angles and health (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.ALLOCATOR, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        t = self.vehicle.thrusters
        self.names = t.names
        base = self.vehicle.baseline_configuration
        self.allocator = Allocator(t, self.vehicle.allocation_weights, base.azimuth,
                                   base.elevation)
        self.allocator.solve(np.zeros(6))  # load the compiled solver before the loop
        self.epsilon = float(p['angle_epsilon'])
        self.detect = bool(p['fault_detection'])
        self.window = int(p['detection_window'])
        self.threshold = float(p['efficiency_threshold'])
        self.detector = None  # made at the first state: the step comes from the stamps
        self.health = ThrusterHealth.healthy(t.n)
        self.rebuilds = 0
        self._state_stamp = -1
        self._targets = None  # servo targets (az, el) from thruster_setpoint
        self._last_command = None  # (stamp, u) sent last
        self._fault_step = {}  # thruster index -> first step its feedback disagreed
        self._wrench = None  # (stamp, tau) waiting for the thruster state of its step
        self.pub_cmd = self.create_publisher(JointState, names.THRUSTER_COMMAND, LOOP_QOS)
        self.pub_achieved = self.create_publisher(WrenchStamped, names.WRENCH_ACHIEVED,
                                                  LOOP_QOS)
        self.pub_sat = self.create_publisher(Bool, names.ALLOCATION_SATURATED, LOOP_QOS)
        self.pub_faults = self.create_publisher(FaultEvent, names.FAULTS, LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, STATUS_QOS)
        self.create_subscription(JointState, names.THRUSTER_STATE, self._on_state, LOOP_QOS)
        self.create_subscription(WrenchStamped, names.WRENCH_DESIRED, self._on_wrench,
                                 LOOP_QOS)
        self.create_subscription(JointState, names.THRUSTER_SETPOINT, self._on_setpoint,
                                 LATCHED_QOS)
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        state = self.resolve_topic_name(names.THRUSTER_STATE)
        self.get_logger().info(f'allocating for {self.vehicle.name} ({len(self.names)} '
                               f'thrusters), following {state}'
                               f'{", fault detection on" if self.detect else ""}')

    def _on_change(self, new):
        if 'angle_epsilon' in new:
            self.epsilon = float(new['angle_epsilon'])

    def _on_setpoint(self, msg):
        try:
            self._targets = self.vehicle.thrusters.clip_angles(
                *cv.angles_from_joint_state(msg, self.names, 'thruster_setpoint'))
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster setpoint: {exc}')

    def _on_state(self, msg):
        try:
            stamp, az, el, thrust = cv.thruster_state_from_msg(msg, self.names)
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster state: {exc}', throttle_duration_sec=5.0)
            return
        if stamp < self._state_stamp:  # the simulator was reset: history is void
            self.detector = None
            self._last_command = None
        if self.detect:
            self._check_health(stamp, thrust, az, el)
        a = self.allocator
        if (np.max(np.abs(az - a.azimuth)) > self.epsilon
                or np.max(np.abs(el - a.elevation)) > self.epsilon):
            a.set_angles(az, el)
            self.rebuilds += 1
        self._state_stamp = stamp
        if self._wrench is not None and self._wrench[0] <= self._state_stamp:
            self._allocate()

    def _check_health(self, stamp, thrust, az, el):
        if self.detector is None:
            if self._state_stamp < 0 or stamp <= self._state_stamp:
                self._state_stamp = stamp
                return
            dt = (stamp - self._state_stamp) * 1e-9
            self.detector = FaultDetector(self.vehicle.thrusters, dt, window=self.window,
                                          efficiency_threshold=self.threshold)
        targets = self._targets if self._targets is not None else (az, el)
        command = None
        if self._last_command is not None and self._last_command[0] < stamp:
            command = self._last_command[1]
        found = self.detector.update(command, thrust, az, el, *targets)
        for i, fault in found:
            self.health = self.health.with_fault(i, fault, az[i], el[i])
            self.allocator.set_efficiency(self.health.efficiency)
            self._announce(stamp, i, fault)
        if found:
            self._publish_diagnostics()

    def _announce(self, stamp, i, fault):
        msg = FaultEvent()
        msg.header.stamp = cv.ns_to_time(stamp)
        msg.header.frame_id = cv.BODY_FRAME
        msg.thruster = self.names[i]
        msg.kind = fault.kind
        msg.efficiency = float(self.health.efficiency[i])
        msg.azimuth = float(self.health.azimuth[i]) if self.health.stuck[i] else 0.0
        msg.elevation = float(self.health.elevation[i]) if self.health.stuck[i] else 0.0
        msg.source = 'detected'
        msg.detection_steps = int(self.detector.window)
        msg.message = (f'{fault.describe()} (from its feedback, t = {stamp * 1e-9:.2f} s); '
                       'allocating around it from this step')
        self.pub_faults.publish(msg)
        self.get_logger().error(f'thruster fault detected: {msg.message}')

    def _publish_diagnostics(self):
        out = DiagnosticArray()
        out.header.stamp = cv.ns_to_time(max(self._state_stamp, 0))
        h = self.health
        prefix = self.get_fully_qualified_name()
        for i, name in enumerate(self.names):
            st = DiagnosticStatus(name=f'{prefix}: thruster {name}', hardware_id=name)
            if h.efficiency[i] == 0.0:
                st.level, st.message = DiagnosticStatus.ERROR, 'dead: no thrust'
            elif h.stuck[i]:
                st.level = DiagnosticStatus.ERROR
                st.message = (f'servo stuck at {np.degrees(h.azimuth[i]):.1f} / '
                              f'{np.degrees(h.elevation[i]):.1f} deg')
            elif h.efficiency[i] < 1.0:
                st.level = DiagnosticStatus.WARN
                st.message = f'degraded: {h.efficiency[i]:.0%} of its thrust'
            else:
                st.level, st.message = DiagnosticStatus.OK, 'ok'
            est = self.detector.estimate[i] if self.detector is not None else 1.0
            st.values = [KeyValue(key='efficiency', value=f'{h.efficiency[i]:.3f}'),
                         KeyValue(key='efficiency_estimate', value=f'{est:.3f}'),
                         KeyValue(key='stuck', value=str(bool(h.stuck[i])).lower()),
                         KeyValue(key='azimuth_deg', value=f'{np.degrees(h.azimuth[i]):.2f}'
                                  if h.stuck[i] else ''),
                         KeyValue(key='elevation_deg',
                                  value=f'{np.degrees(h.elevation[i]):.2f}' if h.stuck[i]
                                  else '')]
            out.status.append(st)
        self.pub_diag.publish(out)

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
        self._last_command = (stamp, result.thrust)
        self.pub_cmd.publish(cv.thrust_command_msg(stamp, self.names, result.thrust))
        self.pub_achieved.publish(cv.wrench_msg(stamp, result.achieved))
        self.pub_sat.publish(Bool(data=result.saturated))


def main(args=None):
    """Run the allocator node."""
    return run(AllocatorNode, args, name=names.ALLOCATOR)


console = entry(main)

if __name__ == '__main__':
    console()
