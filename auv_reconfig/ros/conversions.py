"""Messages <-> numpy arrays and core objects: the one place that knows field layouts.

Frames (named in every header): ``world_ned`` is Fossen's NED world frame,
``base_link_frd`` the body frame (forward, right, down). Conventions:

* ``nav_msgs/Odometry``: pose = NED position of the body origin and the
  quaternion of body FRD in NED built from the zyx Euler angles (φ, θ, ψ);
  twist = body-frame ν = (u, v, w, p, q, r).
* ``sensor_msgs/JointState`` for thrusters: joints ``<thruster>_azimuth`` and
  ``<thruster>_elevation`` (position rad, velocity rad/s) and
  ``<thruster>_propeller`` (velocity = propeller speed rad/s, effort = thrust N).
* ``trajectory_msgs/MultiDOFJointTrajectory`` reference: one point per control
  step, joint ``tracking_point``; translation = NED reference of the tracking
  point, rotation from (0, 0, ψ_d) (roll and pitch references are zero),
  velocities / accelerations: linear = NED rates (m/s, m/s²), angular = Euler
  angle rates (φ̇, θ̇, ψ̇) and their derivatives (rad/s, rad/s²) — what the
  computed-torque law takes as η̇_d, η̈_d.
* Stamps: integer nanoseconds of sim time; the lockstep loop matches messages
  of one control step by their exact stamp.

Every ``*_from_msg`` validates and raises ``ValueError`` naming the field.
"""

import math
from array import array
from functools import lru_cache

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, Point, Transform, Twist, Vector3, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from auv_reconfig.core.configuration import (
    TRACKING_POINT_LIMIT,
    PropulsionConfig,
    check_configuration,
)
from auv_reconfig.core.faults import ThrusterHealth
from auv_reconfig.core.schema import Fields
from auv_reconfig.core.tasks import load_task
from auv_reconfig.core.vehicle import Vehicle

WORLD_FRAME = 'world_ned'
BODY_FRAME = 'base_link_frd'
REFERENCE_JOINT = 'tracking_point'
BODY_POINT_JOINT = 'tracking_point_body'  # the body point a reference is for (optional)


# -- time ---------------------------------------------------------------------
def ns_to_time(ns):
    """builtin_interfaces/Time from integer nanoseconds."""
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_to_ns(stamp):
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def seconds_to_ns(seconds):
    """Integer nanoseconds of a duration in s (rounded)."""
    return int(round(seconds * 1e9))


# -- attitude -----------------------------------------------------------------
def quaternion_from_euler(phi, theta, psi):
    """(x, y, z, w) of the zyx rotation R = Rz(ψ) Ry(θ) Rx(φ) (body FRD in NED)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def euler_from_quaternion(x, y, z, w):
    """Zyx Euler angles (φ, θ, ψ), rad, of a quaternion (normalised here)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0 or not math.isfinite(norm):
        raise ValueError(f'orientation: not a rotation quaternion, got {(x, y, z, w)}')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return phi, theta, psi


# -- odometry -----------------------------------------------------------------
def odometry_msg(stamp_ns, eta, nu):
    """nav_msgs/Odometry of pose ``eta`` (6,) NED and body velocity ``nu`` (6,)."""
    msg = Odometry()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BODY_FRAME
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = float(eta[0]), float(eta[1]), float(eta[2])
    q = quaternion_from_euler(float(eta[3]), float(eta[4]), float(eta[5]))
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = float(nu[0]), float(nu[1]), float(nu[2])
    t.angular.x, t.angular.y, t.angular.z = float(nu[3]), float(nu[4]), float(nu[5])
    return msg


def state_from_odometry(msg):
    """(η (6,), ν (6,)) from a nav_msgs/Odometry in the conventions above."""
    p = msg.pose.pose
    o = p.orientation
    t = msg.twist.twist
    eta = np.array([p.position.x, p.position.y, p.position.z,
                    *euler_from_quaternion(o.x, o.y, o.z, o.w)])
    nu = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])
    if not (np.isfinite(eta).all() and np.isfinite(nu).all()):
        raise ValueError('odometry: pose and twist must be finite')
    return eta, nu


# -- thrusters ----------------------------------------------------------------
def thruster_joint_names(thruster_names):
    """Joint names of a thruster set: all azimuths, all elevations, all propellers."""
    return ([f'{n}_azimuth' for n in thruster_names]
            + [f'{n}_elevation' for n in thruster_names]
            + [f'{n}_propeller' for n in thruster_names])


def thruster_state_msg(stamp_ns, names, azimuth, elevation, azimuth_rate, elevation_rate,
                       speed, thrust):
    """sensor_msgs/JointState of measured angles (rad, rad/s) and propellers (rad/s, N)."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = BODY_FRAME
    zero = np.zeros(len(names))
    msg.name = thruster_joint_names(names)
    msg.position = _doubles(azimuth, elevation, zero)
    msg.velocity = _doubles(azimuth_rate, elevation_rate, speed)
    msg.effort = _doubles(zero, zero, thrust)
    return msg


def _doubles(*parts):
    """The ``array('d')`` a message's float64 sequence takes as is (no per-element check)."""
    return array('d', np.concatenate(parts, dtype=float).tobytes())


@lru_cache(maxsize=64)
def _joint_slots(joints, names, suffix):
    """Indices of ``<name>_<suffix>`` in the tuple ``joints``, or the first name missing."""
    index = {name: i for i, name in enumerate(joints)}
    missing = [f'{n}_{suffix}' for n in names if f'{n}_{suffix}' not in index]
    if missing:
        return missing[0]
    return np.array([index[f'{n}_{suffix}'] for n in names], dtype=np.intp)


def _joint_values(msg, names, suffix, attr, field):
    # The joint names of a stream rarely change: their indices are computed once.
    idx = _joint_slots(tuple(msg.name), tuple(names), suffix)
    if isinstance(idx, str):
        raise ValueError(f'{field}: joint {idx!r} is missing (joints: {list(msg.name)})')
    values = getattr(msg, attr)
    if len(values) < len(msg.name):
        raise ValueError(f'{field}: {attr} has {len(values)} entries for {len(msg.name)} '
                         'joints')
    out = np.asarray(values, dtype=float)[idx]
    if not np.isfinite(out).all():
        raise ValueError(f'{field}: {attr} of {suffix} joints must be finite, got '
                         f'{out.tolist()}')
    return out


def angles_from_joint_state(msg, names, field='thruster_state'):
    """(azimuth (N,), elevation (N,)) rad from a JointState's positions."""
    return (_joint_values(msg, names, 'azimuth', 'position', field),
            _joint_values(msg, names, 'elevation', 'position', field))


def thrust_from_joint_state(msg, names, field='thruster_state'):
    """Propeller thrusts (N,) N from a JointState's efforts."""
    return _joint_values(msg, names, 'propeller', 'effort', field)


def thruster_state_from_msg(msg, names):
    """(stamp ns, azimuth (N,), elevation (N,), thrust (N,)) of a thruster_state JointState."""
    az, el = angles_from_joint_state(msg, names)
    return time_to_ns(msg.header.stamp), az, el, thrust_from_joint_state(msg, names)


def thrust_command_msg(stamp_ns, names, thrust):
    """sensor_msgs/JointState with one ``<thruster>_propeller`` effort (N) per thruster."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = BODY_FRAME
    msg.name = [f'{n}_propeller' for n in names]
    msg.effort = _doubles(thrust)
    return msg


def angle_setpoint_msg(stamp_ns, names, azimuth, elevation):
    """sensor_msgs/JointState of angle targets (positions, rad)."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = BODY_FRAME
    msg.name = [f'{n}_azimuth' for n in names] + [f'{n}_elevation' for n in names]
    msg.position = [float(v) for v in azimuth] + [float(v) for v in elevation]
    return msg


# -- wrenches -----------------------------------------------------------------
def wrench_msg(stamp_ns, tau):
    """geometry_msgs/WrenchStamped of a body wrench τ (6,), N and N m, in base_link_frd."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = BODY_FRAME
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = float(tau[0]), float(tau[1]), float(tau[2])
    t.x, t.y, t.z = float(tau[3]), float(tau[4]), float(tau[5])
    return msg


def wrench_from_msg(msg):
    """τ (6,) from a WrenchStamped; it must be in base_link_frd and finite."""
    if msg.header.frame_id not in (BODY_FRAME, ''):
        raise ValueError(f'wrench: header.frame_id must be {BODY_FRAME!r}, got '
                         f'{msg.header.frame_id!r}')
    f, t = msg.wrench.force, msg.wrench.torque
    tau = np.array([f.x, f.y, f.z, t.x, t.y, t.z])
    if not np.isfinite(tau).all():
        raise ValueError(f'wrench: must be finite, got {tau.tolist()}')
    return tau


def accel_msg(stamp_ns, w):
    """geometry_msgs/AccelStamped of the controller's integral acceleration w (6,), world_ned.

    linear: NED m/s^2 of the tracking point; angular: Euler-angle rad/s^2.
    """
    msg = AccelStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    a = msg.accel
    a.linear.x, a.linear.y, a.linear.z = float(w[0]), float(w[1]), float(w[2])
    a.angular.x, a.angular.y, a.angular.z = float(w[3]), float(w[4]), float(w[5])
    return msg


def accel_from_msg(msg):
    """The integral acceleration w (6,) of an AccelStamped."""
    a = msg.accel
    return np.array([a.linear.x, a.linear.y, a.linear.z, a.angular.x, a.angular.y,
                     a.angular.z])


# -- reference ----------------------------------------------------------------
def reference_msg(stamp_ns, pose, vel, acc, tracking_point=None):
    """MultiDOFJointTrajectory holding the reference of one control step (see module).

    With ``tracking_point`` (3,) m, body FRD, a second joint (``BODY_POINT_JOINT``,
    its translation) says which body point the reference is for: the controller
    takes it at exactly this step, so a configuration with another tracking point
    switches with its reference, whatever the parameter service's latency.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = [REFERENCE_JOINT]
    point = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in pose[:3])
    q = quaternion_from_euler(0.0, 0.0, float(pose[5]))
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
    point.transforms = [tf]
    point.velocities = [_twist(vel)]
    point.accelerations = [_twist(acc)]
    if tracking_point is not None:
        msg.joint_names.append(BODY_POINT_JOINT)
        body = Transform()
        body.translation.x, body.translation.y, body.translation.z = (
            float(v) for v in tracking_point)
        body.rotation.w = 1.0
        point.transforms.append(body)
        point.velocities.append(Twist())
        point.accelerations.append(Twist())
    msg.points = [point]
    return msg


def _twist(v):
    t = Twist()
    t.linear.x, t.linear.y, t.linear.z = float(v[0]), float(v[1]), float(v[2])
    t.angular.x, t.angular.y, t.angular.z = float(v[3]), float(v[4]), float(v[5])
    return t


def reference_from_msg(msg):
    """(pose, vel, acc, tracking point) from a reference message; ψ comes back wrapped.

    pose, vel, acc (6,) each; the tracking point (3,) m, body FRD, when the message
    names it (``BODY_POINT_JOINT``), else None.
    """
    if msg.header.frame_id != WORLD_FRAME:
        raise ValueError(f'reference: header.frame_id must be {WORLD_FRAME!r}, got '
                         f'{msg.header.frame_id!r}')
    names = list(msg.joint_names)
    if len(msg.points) != 1 or len(msg.points[0].transforms) != max(1, len(names)) \
            or names not in ([], [REFERENCE_JOINT], [REFERENCE_JOINT, BODY_POINT_JOINT]):
        raise ValueError(f'reference: needs one point with a transform for {REFERENCE_JOINT} '
                         f'(and one for {BODY_POINT_JOINT}), got {len(msg.points)} points, '
                         f'joints {names}')
    point = msg.points[0]
    r_p = None
    if len(names) == 2:
        b = point.transforms[1].translation
        r_p = np.array([b.x, b.y, b.z])
        if not np.isfinite(r_p).all() or np.any(np.abs(r_p) > TRACKING_POINT_LIMIT):
            raise ValueError(f'reference: {BODY_POINT_JOINT} must be finite and within '
                             f'{TRACKING_POINT_LIMIT:g} m, got {r_p.tolist()}')
    tf = point.transforms[0]
    r = tf.rotation
    psi = euler_from_quaternion(r.x, r.y, r.z, r.w)[2]
    pose = np.array([tf.translation.x, tf.translation.y, tf.translation.z, 0.0, 0.0, psi])
    vel = _twist_array(point.velocities)
    acc = _twist_array(point.accelerations)
    for key, value in (('pose', pose), ('velocity', vel), ('acceleration', acc)):
        if not np.isfinite(value).all():
            raise ValueError(f'reference: {key} must be finite, got {value.tolist()}')
    return pose, vel, acc, r_p


def _twist_array(twists):
    if not twists:
        return np.zeros(6)
    t = twists[0]
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                     t.angular.z])


# -- configurations, tasks, fitness ---------------------------------------------


def config_to_msg(config, msg_type):
    """auv_reconfig_interfaces/PropulsionConfig (``msg_type``) of a core configuration."""
    msg = msg_type()
    msg.name = str(config.name)
    msg.azimuth = [float(v) for v in config.azimuth]
    msg.elevation = [float(v) for v in config.elevation]
    msg.kp = [float(v) for v in config.kp]
    msg.kd = [float(v) for v in config.kd]
    msg.ki = [float(v) for v in config.ki]
    rp = config.tracking_point
    msg.tracking_point = Point(x=float(rp[0]), y=float(rp[1]), z=float(rp[2]))
    return msg


def config_from_msg(msg, vehicle: Vehicle, field='current'):
    """Core PropulsionConfig from a message, checked against ``vehicle``.

    ``configuration.check_configuration`` decides: a bad value raises ValueError
    naming ``<field>.<key>[i]`` (thruster count, finiteness, angle bounds, gain
    limits, the tracking point, the integral loop's stability); an angle within
    ``ANGLE_TOLERANCE`` of a bound is taken as that bound.
    """
    p = msg.tracking_point
    config = PropulsionConfig(
        name=msg.name or 'requested', azimuth=np.array(msg.azimuth, dtype=float),
        elevation=np.array(msg.elevation, dtype=float), kp=np.array(msg.kp, dtype=float),
        kd=np.array(msg.kd, dtype=float), ki=np.array(msg.ki, dtype=float),
        tracking_point=np.array([p.x, p.y, p.z], dtype=float))
    return check_configuration(config, vehicle, prefix=f'{field}.')


def task_to_msg(task, msg_type):
    """auv_reconfig_interfaces/TaskSpec (``msg_type``) of a core Task."""
    msg = msg_type()
    msg.name = task.name
    msg.kind = task.kind
    msg.duration = float(task.duration)
    msg.dt = float(task.dt)
    msg.start = Point(x=float(task.start[0]), y=float(task.start[1]), z=float(task.start[2]))
    msg.goal = Point(x=float(task.goal[0]), y=float(task.goal[1]), z=float(task.goal[2]))
    msg.center = Point(x=float(task.center[0]), y=float(task.center[1]),
                       z=float(task.center[2]))
    msg.radius = float(task.radius)
    msg.turns = float(task.turns)
    msg.depth_change = float(task.depth_change)
    msg.start_angle = float(task.start_angle)
    msg.speed = float(task.speed)
    msg.yaw = float(task.yaw)
    msg.start_time = float(task.start_time)
    msg.current = Vector3(x=float(task.current[0]), y=float(task.current[1]),
                          z=float(task.current[2]))
    return msg


def _point(p):
    return (float(p.x), float(p.y), float(p.z))


def task_from_msg(msg, field='task'):
    """Core Task from a TaskSpec; raises ValueError naming the field and value.

    The message is read through the same loader as a mission file's task
    (``tasks.load_task``), so a request and a YAML task obey the same rules.
    """
    name = str(msg.name)
    if not name.strip():
        raise ValueError(f'{field}.name: must not be empty, got {name!r}')
    # Every field must be finite, also those this kind of task does not use.
    for key in ('duration', 'dt', 'radius', 'turns', 'depth_change', 'start_angle', 'speed',
                'yaw', 'start', 'goal', 'center', 'current', 'start_time'):
        value = getattr(msg, key)
        value = _point(value) if hasattr(value, 'x') else float(value)
        if not np.isfinite(value).all():
            raise ValueError(f'{field}.{key}: must be finite, got {value}')
    data = {'name': name, 'kind': str(msg.kind), 'dt': float(msg.dt),
            'duration': float(msg.duration), 'current': list(_point(msg.current))}
    if msg.start_time:
        data['start_time'] = float(msg.start_time)
    if msg.kind == 'survey':
        data.update(center=list(_point(msg.center)), radius=float(msg.radius),
                    turns=float(msg.turns), depth_change=float(msg.depth_change),
                    start_angle_deg=math.degrees(msg.start_angle), speed=float(msg.speed))
    else:
        data.update(start=list(_point(msg.start)), goal=list(_point(msg.goal)),
                    yaw_deg=math.degrees(msg.yaw))
        if msg.kind == 'transit' or msg.speed != 0.0:
            data['speed'] = float(msg.speed)  # 0 on station keeping: the loader's default
    return load_task(Fields(data, '', field), default_dt=float(msg.dt))


def fitness_to_msg(fitness, msg_type):
    """auv_reconfig_interfaces/TaskFitness (``msg_type``) of a core optimizer Fitness."""
    msg = msg_type()
    msg.tracking_ise = float(fitness.ise)
    msg.tracking_rms = float(fitness.rms)
    msg.energy = float(fitness.energy)
    msg.saturation = float(fitness.saturation)
    msg.objective = float(fitness.objective)
    msg.diverged = bool(fitness.diverged)
    msg.rms_origin = float(fitness.rms_origin)
    msg.rms_bow = float(fitness.rms_bow)
    return msg


def fitness_from_msg(msg):
    """Plain dict of a TaskFitness message (for logs and result files)."""
    return {'ise': msg.tracking_ise, 'rms': msg.tracking_rms, 'energy': msg.energy,
            'saturation': msg.saturation, 'objective': msg.objective,
            'diverged': bool(msg.diverged), 'rms_origin': msg.rms_origin,
            'rms_bow': msg.rms_bow}


_ENSEMBLE_FIELDS = ('members', 'objective', 'mean_rms', 'worst_rms', 'mean_rms_bow',
                    'worst_rms_bow', 'mean_energy', 'worst_energy', 'worst_saturation', 'lost')


def ensemble_to_msg(fitness, msg_type):
    """auv_reconfig_interfaces/EnsembleFitness of a core optimizer EnsembleFitness."""
    msg = msg_type()
    for key in _ENSEMBLE_FIELDS:
        value = getattr(fitness, key)
        setattr(msg, key, int(value) if key in ('members', 'lost') else float(value))
    return msg


def ensemble_from_msg(msg):
    """Plain dict of an EnsembleFitness message."""
    return {key: getattr(msg, key) for key in _ENSEMBLE_FIELDS}


def health_from_request(request, vehicle, field='request'):
    """Known ThrusterHealth of a Reconfigure request (empty arrays: all healthy)."""
    n = vehicle.thrusters.n
    eff = list(request.efficiency)
    stuck = list(request.stuck)
    az, el = list(request.stuck_azimuth), list(request.stuck_elevation)
    if not (eff or stuck or az or el):
        return ThrusterHealth.healthy(n)
    eff = eff or [1.0] * n
    stuck = stuck or [False] * n
    az = az or [math.nan] * n
    el = el or [math.nan] * n
    for key, values in (('efficiency', eff), ('stuck', stuck), ('stuck_azimuth', az),
                        ('stuck_elevation', el)):
        if len(values) != n:
            raise ValueError(f'{field}.{key}: needs {n} entries (one per thruster of '
                             f'{vehicle.name}: {", ".join(vehicle.thrusters.names)}) or none, '
                             f'got {len(values)}')
    try:
        return ThrusterHealth.from_arrays(eff, stuck, az, el)
    except ValueError as exc:
        raise ValueError(f'{field}.{exc}') from None


def health_to_request(request, health):
    """Fill a Reconfigure request's health fields from a ThrusterHealth (all healthy: empty)."""
    if not health.any_fault:
        return request
    request.efficiency = [float(v) for v in health.efficiency]
    request.stuck = [bool(v) for v in health.stuck]
    request.stuck_azimuth = [float(v) if s else 0.0 for v, s in zip(health.azimuth,
                                                                    health.stuck, strict=True)]
    request.stuck_elevation = [float(v) if s else 0.0
                               for v, s in zip(health.elevation, health.stuck, strict=True)]
    return request
