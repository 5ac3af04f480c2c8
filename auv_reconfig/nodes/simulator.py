"""Simulator node: the truth plant (``core.plant``) stepped in lockstep with the loop.

Owns time. For control step k it publishes ``thruster_state``, ``odom`` and
``/clock`` stamped t_k = k dt, then waits for the ``thruster_command`` stamped
t_k (computed from that very odometry), holds it over one RK4 step and
publishes step k + 1. So the distributed loop is the in-process rollout step
for step. ``real_time_factor`` sets the pace (0 or inf: as fast as the loop
closes); it is kept as an average: the loop runs up to ``pace_window`` s of
wall time ahead of its schedule before it sleeps (to the due time of its step:
steps then go in bursts, and a paced step costs about what a flat-out one does,
``bench/bench_loop.py``), and a loop that fell behind (e.g. while the GA
shares the CPU) catches up afterwards, unless it is more than ``CATCH_UP`` s of
wall time late. A command that has not arrived within ``command_timeout`` s of
wall time (and is still missing one watchdog period later, so that a command
queued while this process was held up is not mistaken for a lost one) is missed:
the step is taken with the last command and counted. Mean / p99 / max of the wall
period per step and of the loop latency (with the sim time of the slowest step),
and the missed steps go to the log every ``stats_period`` s and at exit, and to
``stats_file`` (JSON) when set.

Truth and nominal: the plant integrates the *truth*, which may differ from the
vehicle file's nominal model the controller, allocator and optimizer use:
``perturbation_seed`` >= 0 draws one truth from the file's ``uncertainty:``
block; otherwise the ``truth_*`` factors and ``current_error`` give it
explicitly (all 1 and 0: the nominal model). ``sensor_noise`` adds the file's
measurement noise to the published odometry (seeded by ``noise_seed``). The
truth is logged at start-up; nodes other than this one never see it.

Thruster angles follow ``thruster_setpoint`` through the rate-limited servo
model; ``current`` (NED, m/s) is the planned current the supervisor sets per
task (the true one adds ``current_error``); ``~/reset`` (std_srvs/Trigger) puts
the vehicle back at its initial state at t = 0; ``~/inject_fault``
(auv_reconfig_interfaces/InjectFault) makes a thruster dead, weak or stuck, or
clears it, and each change is published on ``faults`` (source "injected").

What a viewer draws of the vehicle is this node's: it owns the state, the
thruster angles, thrusts and health. On a wall-clock timer of
``visualization_rate_hz`` (not per control step) it publishes on
``visualization`` (visualization_msgs/MarkerArray, ``world_ned``) the hull, each
thruster coloured by health with its thrust arrow, and the flown path
(``core.scene``; the path, which changes slowly, in every ``PATH_EVERY``-th array
only, its message grown point by point), and ``/tf`` where tf2_msgs is importable.
"""

import json
import math
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from auv_reconfig.core import defaults
from auv_reconfig.core.configuration import resolve_configuration
from auv_reconfig.core.faults import parse_fault
from auv_reconfig.core.files import write_atomic
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plant import Plant
from auv_reconfig.core.policy import FINAL_STATES
from auv_reconfig.core.rollout import initial_state
from auv_reconfig.core.scene import Trail, body_quaternion, thruster_frames, vehicle_shapes
from auv_reconfig.core.uncertainty import Perturbation, drawn_truth
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros import markers
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare, resolve_path
from auv_reconfig.ros.qos import LATCHED_QOS, LOOP_QOS, STATUS_QOS, VISUAL_QOS
from auv_reconfig.ros.runner import entry, run
from auv_reconfig_interfaces.msg import FaultEvent, MissionStatus, RecorderStatus
from auv_reconfig_interfaces.srv import InjectFault


def _rtf_check(value):
    if value < 0 or math.isnan(value):
        return f'real_time_factor: must be >= 0 (0 or inf = as fast as possible), got {value}'
    return None


PATH_EVERY = 4  # the flown path goes out with every 4th marker array (1 Hz at 4 Hz)
CATCH_UP = 10.0  # wall s: a loop that fell behind by less catches up (the RTF is an average)


def pacing(anchor, now, sim_time, rtf, window):
    """(wall s to sleep before the step at ``sim_time`` goes, the anchor to keep).

    ``anchor`` = (wall, sim) the pace is counted from (None: from this step). The
    step is due at ``anchor wall + (sim_time - anchor sim) / rtf``; it sleeps until
    then only once it is more than ``window`` s ahead, so steps go in bursts; a loop
    more than ``CATCH_UP`` s behind starts counting again from now.
    """
    if anchor is None:
        anchor = (now, sim_time)
    due = anchor[0] + (sim_time - anchor[1]) / rtf
    if due > now + window:
        return due - now, anchor
    if now - due > CATCH_UP:
        return 0.0, (now, sim_time)  # far behind: do not sprint for long
    return 0.0, anchor
TRUTH_FACTORS = ('truth_added_mass', 'truth_linear_damping', 'truth_quadratic_damping')

PARAMS = [
    Param('vehicle_file', defaults.VEHICLE, 'vehicle YAML (absolute, or relative to '
          'the cwd or the package share dir)', read_only=True),
    Param('mission_file', defaults.MISSION, 'mission YAML: start with the '
          'initial configuration\'s tracking point on the first task start pose (empty: at '
          'initial_pose)', read_only=True),
    Param('initial_pose', [0.0, 0.0, 3.0, 0.0, 0.0, 0.0], 'initial eta (x, y, z m NED; roll, '
          'pitch, yaw rad)', size=6, read_only=True),
    Param('initial_configuration', '', 'configuration giving the initial thruster angles: a '
          'name in the vehicle file, a configuration YAML, or empty for the baseline',
          read_only=True),
    Param('dt', 0.02, 'simulation and control step, s (50 Hz)', lo=1e-3, hi=1.0,
          read_only=True),
    Param('real_time_factor', 5.0, 'sim seconds per wall second at most (0 or inf: as fast '
          'as the loop closes)', lo=0.0, allow_inf=True, check=_rtf_check),
    Param('pace_window', 0.02, 'wall s the loop may run ahead of its real-time schedule '
          'before it sleeps: steps go in bursts with fewer wake-ups (0: each on its own time)',
          lo=0.0, hi=1.0),
    Param('command_timeout', 0.5, 'wall s to wait for the thruster command of a step before '
          'stepping with the last one (a missed control step)', lo=1e-3, hi=60.0),
    Param('current', [0.0, 0.0, 0.0], 'planned ocean current, NED, m/s (the supervisor sets '
          'it per task); the truth adds current_error', size=3, lo=-3.0, hi=3.0),
    Param('perturbation_seed', -1, 'draw the truth plant from the vehicle file\'s uncertainty '
          'block with this seed (-1: use the truth_* factors and current_error)', lo=-1,
          hi=2**31 - 1, read_only=True),
    Param('truth_added_mass', [1.0] * 6, 'truth / nominal added mass, per DOF', size=6,
          lo=0.05, hi=20.0, read_only=True),
    Param('truth_linear_damping', [1.0] * 6, 'truth / nominal linear damping, per DOF',
          size=6, lo=0.05, hi=20.0, read_only=True),
    Param('truth_quadratic_damping', [1.0] * 6, 'truth / nominal quadratic damping, per DOF',
          size=6, lo=0.05, hi=20.0, read_only=True),
    Param('truth_mass', 1.0, 'truth / nominal mass and inertia (displaced volume follows)',
          lo=0.5, hi=2.0, read_only=True),
    Param('truth_thrust', [1.0], 'truth / nominal thrust coefficient: one value for every '
          'thruster, or one per thruster', lo=0.0, hi=2.0, read_only=True),
    Param('current_error', [0.0, 0.0, 0.0], 'true current minus the planned one, NED, m/s',
          size=3, lo=-3.0, hi=3.0, read_only=True),
    Param('sensor_noise', False, 'add the vehicle file\'s sensor noise to the published '
          'odometry', read_only=True),
    Param('noise_seed', 0, 'seed of the sensor noise', lo=0, hi=2**31 - 1, read_only=True),
    Param('wait_for_recorder', False, 'offer the first step only once the recorder reports '
          'it matched this node\'s publishers (so the bag has every message sent)',
          read_only=True),
    Param('recorder_wait', 60.0, 'wall s to wait for the recorder before offering anyway',
          lo=0.0, hi=3600.0, read_only=True),
    Param('stats_file', '', 'JSON file for loop statistics (empty: none)'),
    Param('stats_period', 10.0, 'wall s between loop statistics log lines', lo=0.1),
    Param('visualization_rate_hz', 4.0, 'wall Hz of the vehicle markers on visualization '
          '(and /tf where tf2_msgs is importable); 0: none', lo=0.0, hi=50.0),
]


class LoopStats:
    """Wall period per step, command latency and missed steps of the lockstep loop."""

    def __init__(self):
        self.periods = []
        self.latencies = []
        self.worst_latency = (0.0, 0.0)  # (latency s, sim time) of the slowest command
        self.missed = 0
        self.steps = 0
        self.wall_start = None
        self.wall_last = None
        self.sim_start = 0.0
        self.sim_time = 0.0

    def summary(self):
        """JSON-ready dict, times in ms; rtf = sim s per wall s since the loop closed."""
        def stat(values):
            if not values:
                return {'mean_ms': 0.0, 'p99_ms': 0.0, 'max_ms': 0.0}
            a = np.asarray(values) * 1e3
            return {'mean_ms': float(a.mean()), 'p99_ms': float(np.percentile(a, 99)),
                    'max_ms': float(a.max())}
        wall = (self.wall_last - self.wall_start) if self.wall_start else 0.0
        return {'steps': self.steps, 'missed_steps': self.missed, 'period': stat(self.periods),
                'latency': {**stat(self.latencies), 'max_at_s': self.worst_latency[1]},
                'rtf': (self.sim_time - self.sim_start) / wall if wall > 0 else 0.0,
                'wall_time': wall, 'sim_time': self.sim_time,
                # time.monotonic() is one clock for every process of the machine: the
                # bring-up measures the nodes' CPU time over exactly this window.
                'wall_window': [self.wall_start, self.wall_last]}

    def line(self):
        """One log line of the summary."""
        s = self.summary()
        return (f"control loop: {s['steps']} steps, period mean {s['period']['mean_ms']:.2f} ms "
                f"p99 {s['period']['p99_ms']:.2f} ms, latency mean "
                f"{s['latency']['mean_ms']:.2f} ms p99 {s['latency']['p99_ms']:.2f} ms, missed "
                f"{s['missed_steps']}, RTF {s['rtf']:.2f}")


def truth_from_parameters(vehicle, p):
    """The Perturbation the simulator's parameters describe (ValueError naming the field)."""
    n = vehicle.thrusters.n
    noise = int(p['noise_seed']) if p['sensor_noise'] else -1
    if p['perturbation_seed'] >= 0:
        return drawn_truth(vehicle, p['perturbation_seed'], noise)
    thrust = list(p['truth_thrust'])
    if len(thrust) not in (1, n):
        raise ValueError(f'truth_thrust: needs 1 or {n} factors (thrusters: '
                         f'{", ".join(vehicle.thrusters.names)}), got {thrust}')
    return Perturbation.from_factors(
        n, added_mass=p['truth_added_mass'], linear_damping=p['truth_linear_damping'],
        quadratic_damping=p['truth_quadratic_damping'], mass=p['truth_mass'], thrust=thrust,
        current_error=p['current_error'], noise_seed=noise)


class SimulatorNode(SuiteNode):
    """Lockstep simulator of one vehicle (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.SIMULATOR, sim_time=False, **kwargs)
        p = declare(self, PARAMS, on_change=self._on_change)
        self.vehicle = load_vehicle(resolve_path(p['vehicle_file'], 'vehicle_file'))
        self.names = self.vehicle.thrusters.names
        try:
            config = resolve_configuration(self.vehicle, p['initial_configuration'])
        except ValueError as exc:
            raise ValueError(f'initial_configuration: {exc}') from None
        eta0 = np.array(p['initial_pose'], dtype=float)
        nu0 = np.zeros(6)
        if p['mission_file']:
            mission = load_mission(resolve_path(p['mission_file'], 'mission_file'))
            x0 = initial_state(mission.tasks[0], config.tracking_point)
            eta0, nu0 = x0[:6], x0[6:]
        self.dt = float(p['dt'])
        self.dt_ns = cv.seconds_to_ns(self.dt)
        truth = truth_from_parameters(self.vehicle, p)
        self.plant = Plant(self.vehicle, self.dt, config.azimuth, config.elevation,
                           p['current'], truth)
        self._initial = (eta0.copy(), nu0.copy(), config.azimuth.copy(),
                         config.elevation.copy())
        self.plant.reset(eta0, nu0, azimuth=config.azimuth, elevation=config.elevation)
        self.plant.step(np.zeros(self.plant.n))  # compile / load the kernels before the loop
        self.plant.reset(eta0, nu0, azimuth=config.azimuth, elevation=config.elevation)
        self.rtf = float(p['real_time_factor'])
        self._pace_window = float(p['pace_window'])
        self.timeout = float(p['command_timeout'])
        self.stats_file = p['stats_file']
        self.stats = LoopStats()
        self._last_command = np.zeros(self.plant.n)
        self._loop_closed = False  # True once the first command arrived: the loop runs
        self._finished = False  # the supervisor said the mission is over: paused
        self._reported = 0  # steps covered by the last final statistics
        self._sent_at = 0.0
        self._anchor = None  # (wall, sim) for real-time pacing

        self.pub_state = self.create_publisher(JointState, names.THRUSTER_STATE, LOOP_QOS)
        self.pub_odom = self.create_publisher(Odometry, names.ODOM, LOOP_QOS)
        self.pub_clock = self.create_publisher(ClockMsg, names.CLOCK, LOOP_QOS)
        self.pub_faults = self.create_publisher(FaultEvent, names.FAULTS, LATCHED_QOS)
        self.create_subscription(JointState, names.THRUSTER_COMMAND, self._on_command,
                                 LOOP_QOS)
        self.create_subscription(JointState, names.THRUSTER_SETPOINT, self._on_setpoint,
                                 LATCHED_QOS)
        self.create_subscription(MissionStatus, names.MISSION_STATUS, self._on_status,
                                 STATUS_QOS)
        self.create_service(Trigger, names.private_topic(names.RESET), self._on_reset)
        self.create_service(InjectFault, names.private_topic(names.INJECT_FAULT),
                            self._on_inject)
        # With a recorder to wait for, nothing goes out before it listens to all of it.
        self._offering = not p['wait_for_recorder']
        self._recorder_wait = (time.monotonic(), float(p['recorder_wait']))
        self._recorder_matched = False  # the recorder's status: its readers matched ours
        if not self._offering:
            self.create_subscription(RecorderStatus, names.RECORDER_STATUS, self._on_recorder,
                                     LATCHED_QOS)
        # Wall-clock timers: on sim time they would wait on the /clock this node itself
        # publishes, and the watchdog could never fire while the loop is stuck.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._watch_period = min(self.timeout / 4, 0.05)
        self._overdue = None  # (stamp, wall) of the step first seen without its command
        self.create_timer(self._watch_period, self._on_watchdog, clock=steady)
        self.create_timer(float(p['stats_period']), self._on_stats, clock=steady)
        self._start_visualization(float(p['visualization_rate_hz']))
        if self._offering:
            self._publish()
        what = 'the nominal model' if truth.is_nominal else truth.describe()
        self.get_logger().info(
            f'simulating {self.vehicle.name} at dt {self.dt} s, real-time factor {self.rtf:g}, '
            f'start eta {np.round(eta0, 3).tolist()}; truth: {what}; waiting for the control '
            'loop')

    # -- parameters --------------------------------------------------------------
    def _on_change(self, new):
        if 'current' in new:
            self.plant.set_current(new['current'])
        if 'real_time_factor' in new:
            self.rtf = float(new['real_time_factor'])
            self._anchor = None
        if 'pace_window' in new:
            self._pace_window = float(new['pace_window'])
        if 'command_timeout' in new:
            self.timeout = float(new['command_timeout'])
        if 'visualization_rate_hz' in new:
            self._vis_timer = self.rate_timer(self._vis_timer,
                                              float(new['visualization_rate_hz']),
                                              self._on_visualization)

    # -- loop --------------------------------------------------------------------
    def _stamp(self):
        return self.plant.k * self.dt_ns

    def _publish(self):
        stamp = self._stamp()
        x = self.plant.x
        thrust = x[12:]
        self.pub_state.publish(cv.thruster_state_msg(
            stamp, self.names, self.plant.azimuth, self.plant.elevation,
            self.plant.azimuth_rate, self.plant.elevation_rate,
            self.vehicle.thrusters.speed(thrust), thrust))
        eta, nu = self.plant.measured()
        self.pub_odom.publish(cv.odometry_msg(stamp, eta, nu))
        self.pub_clock.publish(ClockMsg(clock=cv.ns_to_time(stamp)))
        self._sent_at = time.monotonic()

    def _on_status(self, msg):
        if msg.state in FINAL_STATES and not self._finished:
            self._finished = True
            self.get_logger().info(f'mission {msg.state}: simulation paused at '
                                   f't = {self.plant.time:.2f} s')
            self.report()

    def _on_command(self, msg):
        if self._finished or cv.time_to_ns(msg.header.stamp) != self._stamp():
            return  # a late answer to an earlier step (after a miss or a reset)
        try:
            u = cv.thrust_from_joint_state(msg, self.names, 'thruster_command')
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster command: {exc}',
                                    throttle_duration_sec=5.0)
            return
        now = time.monotonic()
        if not self._loop_closed:
            self._loop_closed = True
            self.stats.wall_start = now
            self.stats.sim_start = self.plant.time
            self.get_logger().info('control loop closed; stepping')
        else:
            latency = now - self._sent_at
            if latency > self.stats.worst_latency[0]:
                self.stats.worst_latency = (latency, self.plant.time)
            self.stats.latencies.append(latency)
        self._last_command = u
        self._advance(u)

    def _on_recorder(self, msg):
        if self._offering:
            return
        got = dict(zip(msg.topics, msg.matched_publishers, strict=False))
        if all(got.get(pub.topic_name, 0) >= 1 for pub in self._recorded()):
            self._recorder_matched = True
            self._offer_when_heard()

    def _recorded(self):
        """The publishers the recorder must hear before the first step goes out."""
        return (self.pub_clock, self.pub_odom, self.pub_state, self.pub_markers)

    def _offer_when_heard(self):
        """Offer the first step once this node's writers matched the recorder too.

        The recorder's status says its readers matched these publishers; the
        writers' side of the match may come later (a step offered before it would
        be missing from the bag), so it is checked here and again by the watchdog.
        """
        if self._recorder_matched and self.heard_by(names.RECORDER,
                                                    self.recorder_ends(self._recorded())):
            self.get_logger().info('recorder listening: offering the first step')
            self._offering = True
            self._publish()

    def _on_watchdog(self):
        if not self._offering:
            self._offer_when_heard()
            if self._offering:
                return
            since, wait = self._recorder_wait
            if time.monotonic() - since > wait:
                self.get_logger().error(f'recorder not listening after {wait:g} s: offering '
                                        'the first step anyway (the bag may miss the start)')
                self._offering = True
                self._publish()
            return
        now = time.monotonic()
        if self._finished or now - self._sent_at < self.timeout:
            return
        if not self._loop_closed:
            self._publish()  # nobody answered yet: offer the first step again
            return
        # A command that came in time can still be queued behind this callback when this
        # process itself was held up: a step is missed only when a second look, a watchdog
        # period later (not a backlog of ticks run back to back), still finds no command.
        stamp = self._stamp()
        first_look = self._overdue
        if first_look is None or first_look[0] != stamp:
            self._overdue = (stamp, now)
            return
        if now - first_look[1] < 0.5 * self._watch_period:
            return
        self._overdue = None
        self.stats.missed += 1
        self.get_logger().warn(f'thruster command for t = {self.plant.time:.3f} s missing '
                               f'after {self.timeout} s; stepping with the last one '
                               f'({self.stats.missed} missed)', throttle_duration_sec=2.0)
        self._advance(self._last_command)

    def _advance(self, u):
        start = self._sent_at
        self.plant.step(u)
        self.stats.steps += 1
        self.stats.sim_time = self.plant.time
        self.stats.wall_last = time.monotonic()
        if self.plant.diverged():
            self.get_logger().error(f'vehicle state diverged at t = {self.plant.time:.2f} s '
                                    '(call ~/reset)', throttle_duration_sec=2.0)
        if 0.0 < self.rtf < math.inf:
            wait, self._anchor = pacing(self._anchor, time.monotonic(), self.plant.time,
                                        self.rtf, self._pace_window)
            if wait > 0.0:
                time.sleep(wait)
        self._publish()
        self.stats.periods.append(self._sent_at - start)

    # -- inputs ------------------------------------------------------------------
    def _on_setpoint(self, msg):
        try:
            az, el = cv.angles_from_joint_state(msg, self.names, 'thruster_setpoint')
            self.plant.set_angle_targets(az, el)
        except ValueError as exc:
            self.get_logger().error(f'ignored thruster setpoint: {exc}')
            return
        self.get_logger().info(
            f'servo targets azimuth {np.round(np.degrees(az), 1).tolist()} deg, elevation '
            f'{np.round(np.degrees(el), 1).tolist()} deg')

    def _on_reset(self, request, response):
        eta0, nu0, az, el = self._initial
        self.plant.reset(eta0, nu0, azimuth=az, elevation=el)
        self._last_command = np.zeros(self.plant.n)
        self._loop_closed = False
        self._finished = False
        self._anchor = None
        self._trail.clear()
        self._publish()
        response.success = True
        response.message = f'reset to eta {np.round(eta0, 3).tolist()} at t = 0'
        self.get_logger().info(response.message)
        return response

    def _on_inject(self, request, response):
        kind = str(request.kind)
        try:
            if kind == 'clear':
                i = self.plant.clear_fault(str(request.thruster))
                fault = None
            else:
                fault = parse_fault(self.vehicle.thrusters, str(request.thruster), kind,
                                    value=float(request.efficiency),
                                    azimuth_deg=float(request.azimuth_deg),
                                    elevation_deg=float(request.elevation_deg), field='request',
                                    other_kinds=('clear',), value_name='efficiency')
                i = self.plant.inject_fault(fault)
        except ValueError as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().error(f'fault injection refused: {exc}')
            return response
        msg = FaultEvent()
        msg.header.stamp = cv.ns_to_time(self._stamp())
        msg.header.frame_id = cv.BODY_FRAME
        msg.thruster = self.names[i]
        msg.kind = kind
        msg.efficiency = float(self.plant.health.efficiency[i])
        msg.azimuth = float(self.plant.azimuth[i])
        msg.elevation = float(self.plant.elevation[i])
        msg.source = 'cleared' if fault is None else 'injected'
        what = f'{self.names[i]} repaired' if fault is None else fault.describe()
        msg.message = f'{what} at t = {self.plant.time:.2f} s'
        self.pub_faults.publish(msg)
        response.success = True
        response.message = msg.message
        self.get_logger().warn(f'fault {msg.source}: {msg.message}')
        return response

    # -- visualization ---------------------------------------------------------------
    def _start_visualization(self, rate_hz):
        """Publishers of the markers (and /tf) and their wall-clock timer (none at 0 Hz)."""
        self._trail = Trail()
        self._drawn_at = None  # the step last drawn
        self._path = None  # (trail generation, Marker message of the path)
        self._ticks = 0
        self.pub_markers = self.create_publisher(MarkerArray, names.VISUALIZATION, VISUAL_QOS)
        self.pub_tf = None
        if markers.TF_AVAILABLE:
            from tf2_msgs.msg import TFMessage

            self.pub_tf = self.create_publisher(TFMessage, names.TF, LOOP_QOS)
        else:
            self.get_logger().info(markers.tf_note())
        self._vis_timer = self.rate_timer(None, rate_hz, self._on_visualization)

    def _on_visualization(self):
        stamp = self._stamp()
        if not self._offering or stamp == self._drawn_at:
            return  # nothing offered yet (the recorder would miss it), or nothing new
        self._drawn_at = stamp
        eta = self.plant.eta
        added = self._trail.add(eta[:3])
        shapes = vehicle_shapes(self.vehicle, eta, self.plant.azimuth, self.plant.elevation,
                                self.plant.thrust, self.plant.health)
        array = markers.marker_array(shapes, stamp)
        if self._path is None or self._path[0] != self._trail.generation:
            self._path = (self._trail.generation, markers.marker(self._trail.shape(), stamp))
        elif added:
            markers.append_point(self._path[1], eta[:3])
        if self._ticks % PATH_EVERY == 0:
            self._path[1].header.stamp = array.markers[0].header.stamp
            array.markers.append(self._path[1])
        self._ticks += 1
        self.pub_markers.publish(array)
        if self.pub_tf is not None:
            self.pub_tf.publish(markers.tf_message(
                stamp, eta, body_quaternion(eta),
                thruster_frames(self.vehicle, self.plant.azimuth, self.plant.elevation)))

    # -- statistics ----------------------------------------------------------------
    def _on_stats(self):
        if self._loop_closed:
            self.get_logger().info(self.stats.line())
            self._write_stats()

    def _write_stats(self):
        if self.stats_file:
            write_atomic(self.stats_file, json.dumps(self.stats.summary(), indent=2))

    def report(self):
        """Final statistics line and file (once per mission end)."""
        if self.stats.steps and self._reported != self.stats.steps:
            self._reported = self.stats.steps
            self.get_logger().info('final ' + self.stats.line())
            self._write_stats()

    def close(self):
        """Before the node goes: the final statistics, then the base class's close."""
        self.report()
        super().close()


def main(args=None):
    """Run the simulator node."""
    return run(SimulatorNode, args, name=names.SIMULATOR)


console = entry(main)

if __name__ == '__main__':
    console()
