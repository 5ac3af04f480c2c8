"""What a viewer draws of a vehicle and its mission: shapes in the NED world frame.

Pure geometry (no ROS): the nodes turn these ``Shape`` rows into
visualization_msgs markers (``ros/markers.py``) and the report draws the same
geometry in its animation (``analysis/animation.py``).

Frames: ``world_ned`` (x north, y east, z down, m) and the body frame FRD;
R(Θ) = ``Rzyx`` (Fossen 2011, eq. 2.18) takes body vectors into NED. Thruster i
sits at r_i (body, m) and pushes along d_i = (cos ε cos α, cos ε sin α, sin ε)
for azimuth α and elevation ε (``thrusters.directions``), so its force on the
vehicle in NED is T_i R(Θ) d_i: the arrow drawn starts at p + R r_i and ends at
p + R (r_i + k T_i d_i), k = ``ARROW_M_PER_N`` — along the thrust direction for
a forward thrust, against it for a reverse one, and of zero length for none.

The hull is the ellipsoid of the vehicle's mass and inertia: semi-axes a, b, c
with I_x = m (b² + c²) / 5 and the like (a solid ellipsoid's inertia), which is
how the shipped vehicle files size their inertia in the first place.
"""

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .faults import ThrusterHealth
from .math3d import Rzyx
from .tasks import Task
from .thrusters import directions
from .vehicle import Vehicle

ARROW_M_PER_N = 0.02  # m of arrow per N of thrust: 0.8 m at the RSM's 40 N
HEALTH_COLORS = {  # RGBA 0..1
    "ok": (0.10, 0.75, 0.25, 1.0),
    "weak": (1.00, 0.65, 0.00, 1.0),
    "stuck": (0.95, 0.85, 0.10, 1.0),
    "dead": (0.90, 0.10, 0.10, 1.0),
}
HULL_COLOR = (0.95, 0.55, 0.15, 0.85)
TRAIL_COLOR = (0.15, 0.45, 0.95, 1.0)
REFERENCE_COLOR = (0.55, 0.55, 0.55, 1.0)
ACTIVE_REFERENCE_COLOR = (0.20, 0.20, 0.20, 1.0)
TRACKING_POINT_COLOR = (0.85, 0.10, 0.75, 1.0)
WAYPOINT_COLOR = (0.10, 0.60, 0.60, 1.0)
TURBINE_COLOR = (0.35, 0.35, 0.40, 1.0)
TEXT_COLOR = (0.05, 0.05, 0.05, 1.0)
MIN_HULL_AXIS = 0.05  # m: the least semi-axis drawn (an inertia that implies less)


@dataclass(frozen=True)
class Shape:
    """One drawable thing, in ``world_ned`` unless ``frame`` says otherwise.

    ``kind`` is one of ``arrow`` (from ``points[0]`` to ``points[1]``; scale = shaft
    diameter, head diameter, head length, m), ``sphere`` and ``cylinder`` (at
    ``position`` with ``orientation``, a unit quaternion (x, y, z, w) from the
    shape's axes to the frame's, full extents ``scale``, m), ``line_strip`` and
    ``line_list`` (``points``, line width ``scale[0]``), ``points`` (``points``,
    point size ``scale[0:2]``) and ``text`` (``text`` at ``position``, height
    ``scale[2]``). ``color`` is RGBA in 0..1; (``ns``, ``id``) names it for a viewer,
    which replaces a shape by the next one of the same name.
    """

    ns: str
    id: int
    kind: str
    position: tuple[float, ...] = (0.0, 0.0, 0.0)
    orientation: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    color: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    points: np.ndarray | None = field(default=None, compare=False)
    text: str = ""
    frame: str = "world_ned"


def quaternion_from_matrix(R: ArrayLike) -> tuple[float, ...]:  # noqa: N803 - Fossen's symbol
    """Unit quaternion (x, y, z, w) of rotation matrix ``R`` (3, 3), w >= 0."""
    R = np.asarray(R, dtype=float)  # noqa: N806
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = (s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s)
    u = np.asarray(q)
    u = u / np.linalg.norm(u)
    return tuple(float(v) for v in (u if u[3] >= 0 else -u))


def hull_semi_axes(vehicle: Vehicle) -> tuple[float, ...]:
    """Semi-axes (a, b, c) of the vehicle's inertia ellipsoid, m (module docstring).

    From the inertia about the CG (``vehicle.inertia``, kg m²) and the mass (kg).
    """
    ix, iy, iz = (float(v) for v in vehicle.inertia)
    k = 5.0 / float(vehicle.m)
    s2 = np.array([iy + iz - ix, ix + iz - iy, ix + iy - iz]) * k / 2.0  # a², b², c²
    return tuple(float(v) for v in np.sqrt(np.maximum(s2, MIN_HULL_AXIS**2)))


def thruster_health_states(health: ThrusterHealth | None, n: int) -> list[str]:
    """Per thruster ``ok``, ``weak`` (efficiency below 1), ``stuck`` (servo) or ``dead``."""
    if health is None:
        return ["ok"] * n
    out = []
    for i in range(n):
        e = float(health.efficiency[i])
        out.append("dead" if e <= 0.0 else "stuck" if bool(health.stuck[i])
                   else "weak" if e < 1.0 else "ok")
    return out


def thrust_arrows(vehicle: Vehicle, eta: ArrayLike, azimuth: ArrayLike, elevation: ArrayLike,
                  thrust: ArrayLike, k: float = ARROW_M_PER_N) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) of every thruster's arrow in NED, shapes (N, 3) each, m.

    ``eta`` (6,) is the body pose (m, rad), ``azimuth``/``elevation`` (N,) rad the
    thrusters' angles, ``thrust`` (N,) N; ``k`` m of arrow per N.
    """
    eta = np.asarray(eta, dtype=float)
    R = Rzyx(eta[3], eta[4], eta[5])  # noqa: N806
    r = np.asarray(vehicle.thrusters.positions, dtype=float)
    d = directions(azimuth, elevation)
    start = eta[:3] + r @ R.T
    end = start + (np.asarray(thrust, dtype=float)[:, None] * k * d) @ R.T
    return start, end


def vehicle_shapes(vehicle: Vehicle, eta: ArrayLike, azimuth: ArrayLike, elevation: ArrayLike,
                   thrust: ArrayLike, health: ThrusterHealth | None = None,
                   k: float = ARROW_M_PER_N) -> list[Shape]:
    """The hull, each thruster (a ball coloured by health) and its thrust arrow.

    Namespaces: ``hull`` (id 0), ``thruster`` and ``thrust`` (id i per thruster, in
    the vehicle file's order), ``thruster_label`` (the thruster's name).
    """
    eta = np.asarray(eta, dtype=float)
    R = Rzyx(eta[3], eta[4], eta[5])  # noqa: N806
    a, b, c = hull_semi_axes(vehicle)
    shapes = [Shape("hull", 0, "sphere", tuple(eta[:3]), quaternion_from_matrix(R),
                    (2 * a, 2 * b, 2 * c), HULL_COLOR)]
    start, end = thrust_arrows(vehicle, eta, azimuth, elevation, thrust, k)
    states = thruster_health_states(health, vehicle.thrusters.n)
    for i, name in enumerate(vehicle.thrusters.names):
        color = HEALTH_COLORS[states[i]]
        shapes.append(Shape("thruster", i, "sphere", tuple(start[i]), scale=(0.12, 0.12, 0.12),
                            color=color))
        shapes.append(Shape("thrust", i, "arrow", scale=(0.04, 0.09, 0.12), color=color,
                            points=np.array([start[i], end[i]])))
        shapes.append(Shape("thruster_label", i, "text", tuple(start[i] - R[:, 2] * 0.2),
                            scale=(0.0, 0.0, 0.1), color=TEXT_COLOR,
                            text=f"{name} {states[i]}"))
    return shapes


def tracking_shapes(eta: ArrayLike, tracking_point: ArrayLike,
                    reference: ArrayLike) -> list[Shape]:
    """The configuration's tracking point on the vehicle, its reference, the error between.

    ``eta`` (6,) body pose; ``tracking_point`` (3,) body m; ``reference`` (3,) NED m.
    Namespaces ``tracking_point``, ``reference_point``, ``tracking_error`` (id 0).
    """
    eta = np.asarray(eta, dtype=float)
    p = eta[:3] + Rzyx(eta[3], eta[4], eta[5]) @ np.asarray(tracking_point, dtype=float)
    ref = np.asarray(reference, dtype=float)[:3]
    return [Shape("tracking_point", 0, "sphere", tuple(p), scale=(0.1, 0.1, 0.1),
                  color=TRACKING_POINT_COLOR),
            Shape("reference_point", 0, "sphere", tuple(ref), scale=(0.08, 0.08, 0.08),
                  color=ACTIVE_REFERENCE_COLOR),
            Shape("tracking_error", 0, "line_list", scale=(0.02, 0, 0),
                  color=TRACKING_POINT_COLOR, points=np.array([p, ref]))]


def turbine_shapes(turbine: Mapping[str, Any], segments: int = 48) -> list[Shape]:
    """Rotor disc (rim and three blades), nacelle and tower of a mission's ``turbine:``.

    ``turbine`` is the mission file's block (``hub`` NED m, ``rotor_radius`` m,
    ``axis_deg`` rotor axis heading, ``seabed_depth`` m); empty: no shapes.
    Namespace ``turbine`` (ids 0-3).
    """
    if not turbine or "hub" not in turbine:
        return []
    hub = np.asarray(turbine["hub"], dtype=float)
    radius = float(turbine.get("rotor_radius", 0.0))
    psi = math.radians(float(turbine.get("axis_deg", 0.0)))
    axis = np.array([math.cos(psi), math.sin(psi), 0.0])
    side = np.array([-math.sin(psi), math.cos(psi), 0.0])
    down = np.array([0.0, 0.0, 1.0])
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    rim = hub + radius * (np.outer(np.cos(a), side) + np.outer(np.sin(a), down))
    blades = []
    for j in range(3):
        ang = j * 2.0 * math.pi / 3.0 - math.pi / 2.0  # one blade straight up
        blades += [hub, hub + radius * (math.cos(ang) * side + math.sin(ang) * down)]
    seabed = float(turbine.get("seabed_depth", hub[2] + radius))
    # A cylinder's axis is its z: turn z onto the rotor axis.
    z_to_axis = np.column_stack([side, np.cross(axis, side), axis])
    return [
        Shape("turbine", 0, "line_strip", scale=(0.08, 0, 0), color=TURBINE_COLOR, points=rim),
        Shape("turbine", 1, "line_list", scale=(0.15, 0, 0), color=TURBINE_COLOR,
              points=np.array(blades)),
        Shape("turbine", 2, "cylinder", tuple(hub + 0.25 * axis),
              quaternion_from_matrix(z_to_axis), (0.9, 0.9, 2.5), TURBINE_COLOR),
        Shape("turbine", 3, "cylinder", (hub[0], hub[1], (hub[2] + seabed) / 2.0),
              scale=(0.5, 0.5, max(seabed - hub[2], 0.01)), color=TURBINE_COLOR),
    ]


def reference_polyline(task: Task, spacing: float = 0.25) -> np.ndarray:
    """Points (K, 3) NED m of a task's reference path, about ``spacing`` s apart."""
    total = task.total_duration()
    n = max(2, int(math.ceil(total / spacing)) + 1)
    return task.reference(np.linspace(0.0, total, n))[0][:, :3]


def mission_shapes(tasks: Iterable[Task], turbine: Mapping[str, Any] | None = None,
                   active: int | None = None) -> list[Shape]:
    """The mission's structure: turbine, every task's reference path, waypoints, labels.

    ``tasks`` the tasks in order; ``active`` the index of the task flying (drawn
    darker), or None. Namespaces ``turbine``, ``task_reference`` (id = task
    index), ``waypoints`` (id 0: every task's start and end, a survey's centre),
    ``task_label`` (id = task index, at the task's start).
    """
    shapes = list(turbine_shapes(turbine or {}))
    waypoints = []
    for i, task in enumerate(tasks):
        line = reference_polyline(task)
        color = ACTIVE_REFERENCE_COLOR if i == active else REFERENCE_COLOR
        shapes.append(Shape("task_reference", i, "line_strip", scale=(0.03, 0, 0), color=color,
                            points=line))
        waypoints += [line[0], line[-1]]
        if task.kind == "survey":
            waypoints.append(np.asarray(task.center, dtype=float))
        shapes.append(Shape("task_label", i, "text", tuple(line[0] - [0.0, 0.0, 0.5]),
                            scale=(0.0, 0.0, 0.3), color=TEXT_COLOR, text=task.name))
    shapes.append(Shape("waypoints", 0, "points", scale=(0.2, 0.2, 0.0), color=WAYPOINT_COLOR,
                        points=np.array(waypoints)))
    return shapes


class Trail:
    """The flown path: points at least ``spacing`` m apart, at most ``limit`` kept.

    When full, every other point is dropped and the spacing doubles, so a long
    mission keeps its whole path at a coarser resolution in bounded memory.
    """

    def __init__(self, spacing: float = 0.05, limit: int = 2000):
        if not spacing > 0:
            raise ValueError(f"spacing: must be > 0 m, got {spacing}")
        if limit < 4:
            raise ValueError(f"limit: must be >= 4 points, got {limit}")
        self.spacing = float(spacing)
        self.limit = int(limit)
        self.generation = 0  # counts the decimations (and clears): points were dropped
        self._points: list[np.ndarray] = []

    def add(self, p: ArrayLike) -> bool:
        """Append position ``p`` (3,) NED m when it is ``spacing`` from the last one."""
        p = np.asarray(p, dtype=float)[:3]
        if self._points and np.linalg.norm(p - self._points[-1]) < self.spacing:
            return False
        self._points.append(p.copy())
        if len(self._points) > self.limit:
            self._points = self._points[::2] + ([p] if len(self._points) % 2 == 0 else [])
            self.spacing *= 2.0
            self.generation += 1
        return True

    def clear(self) -> None:
        """Forget the path (after a reset)."""
        self._points = []
        self.generation += 1

    @property
    def points(self) -> np.ndarray:
        """The kept points, (K, 3) NED m."""
        return np.array(self._points).reshape(-1, 3)

    def shape(self) -> Shape:
        """The path as a line strip (namespace ``path``, id 0)."""
        return Shape("path", 0, "line_strip", scale=(0.04, 0, 0), color=TRAIL_COLOR,
                     points=self.points)


def thruster_frames(vehicle: Vehicle, azimuth: Sequence[float] | np.ndarray,
                    elevation: Sequence[float] | np.ndarray
                    ) -> list[tuple[str, tuple[float, ...], tuple[float, ...]]]:
    """Per thruster (name, position (3,) body m, quaternion (x, y, z, w)) of its frame.

    The thruster frame's x axis is the thrust direction d_i: its rotation from the
    body frame is R_z(α) R_y(−ε), which takes x onto (cos ε cos α, cos ε sin α, sin ε).
    """
    out = []
    for i, name in enumerate(vehicle.thrusters.names):
        a, e = float(azimuth[i]), float(elevation[i])
        ca, sa, ce, se = math.cos(a), math.sin(a), math.cos(e), math.sin(e)
        rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[ce, 0.0, -se], [0.0, 1.0, 0.0], [se, 0.0, ce]])  # R_y(-ε)
        out.append((name, tuple(float(v) for v in vehicle.thrusters.positions[i]),
                    quaternion_from_matrix(rz @ ry)))
    return out


def body_quaternion(eta: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    """Quaternion (x, y, z, w) of the body attitude R(Θ) of pose ``eta`` (6,)."""
    return quaternion_from_matrix(Rzyx(eta[3], eta[4], eta[5]))
