"""Fast tier: what a viewer draws (``core.scene``) — hull, thrust arrows, frames, mission, path.

The arrows are checked against an independent formulation of the thrust
direction (rotations composed about the body axes, not ``thrusters.directions``),
the hull against the shipped vehicle file's stated size, the thruster frames
against the arrows, and the path against its spacing and memory bound.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from auv_reconfig.core.faults import ThrusterHealth
from auv_reconfig.core.math3d import Rzyx
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.scene import (
    ARROW_M_PER_N,
    HEALTH_COLORS,
    Trail,
    body_quaternion,
    hull_semi_axes,
    mission_shapes,
    quaternion_from_matrix,
    thrust_arrows,
    thruster_frames,
    thruster_health_states,
    turbine_shapes,
    vehicle_shapes,
)
from auv_reconfig.core.vehicle import load_vehicle

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def rsm():
    return load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')


def _rot(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _direction(az, el):
    """Body x turned by the elevation about -y (down is +z), then by the azimuth about z."""
    ry = np.array([[math.cos(-el), 0, math.sin(-el)], [0, 1, 0],
                   [-math.sin(-el), 0, math.cos(-el)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0],
                   [0, 0, 1]])
    return rz @ ry @ np.array([1.0, 0.0, 0.0])


def test_the_hull_is_the_vehicle_files_ellipsoid(rsm):
    a, b, c = hull_semi_axes(rsm)
    # rsm.yaml: "Hull modelled as a 1.5 x 0.5 x 0.4 m ellipsoid; inertia from the ellipsoid".
    assert (a, b) == pytest.approx((0.75, 0.25), abs=1e-9)
    assert c == pytest.approx(0.2, abs=0.01)


def test_thrust_arrows_point_along_the_thrust(rsm):
    rng = np.random.default_rng(4)
    for _ in range(20):
        eta = np.concatenate([rng.uniform(-50, 50, 3), rng.uniform(-0.5, 0.5, 2),
                              rng.uniform(-math.pi, math.pi, 1)])
        az = rng.uniform(-math.pi / 2, math.pi / 2, 4)
        el = rng.uniform(-math.pi / 2, math.pi / 2, 4)
        thrust = rng.uniform(-30, 40, 4)
        start, end = thrust_arrows(rsm, eta, az, el, thrust)
        R = Rzyx(*eta[3:])  # noqa: N806
        for i in range(4):
            assert start[i] == pytest.approx(eta[:3] + R @ rsm.thrusters.positions[i])
            expected = thrust[i] * ARROW_M_PER_N * (R @ _direction(az[i], el[i]))
            assert end[i] - start[i] == pytest.approx(expected, abs=1e-12)


def test_thruster_frames_turn_x_onto_the_thrust(rsm):
    az, el = np.radians([-30, 30, 90, -90]), np.radians([0, 10, 45, 90])
    for i, ((name, pos, q), a, e) in enumerate(zip(thruster_frames(rsm, az, el), az, el,
                                                    strict=True)):
        assert name == rsm.thrusters.names[i] and pos == tuple(rsm.thrusters.positions[i])
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert _rot(q) @ [1, 0, 0] == pytest.approx(_direction(a, e), abs=1e-12)
        assert np.linalg.det(_rot(q)) == pytest.approx(1.0)


def test_quaternions_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(200):
        phi, theta, psi = rng.uniform(-math.pi, math.pi, 3) * [1, 0.49, 1]
        R = Rzyx(phi, theta, psi)  # noqa: N806
        q = quaternion_from_matrix(R)
        assert q[3] >= 0.0 and _rot(q) == pytest.approx(R, abs=1e-12)
        assert body_quaternion([0, 0, 0, phi, theta, psi]) == pytest.approx(q)


def test_health_colours(rsm):
    health = ThrusterHealth.healthy(4)
    assert thruster_health_states(health, 4) == ['ok'] * 4
    from auv_reconfig.core.faults import parse_fault

    health = health.with_fault(0, parse_fault(rsm.thrusters, 'stern_port', 'dead'), 0, 0)
    health = health.with_fault(1, parse_fault(rsm.thrusters, 'stern_starboard', 'efficiency',
                                              value=0.5), 0, 0)
    health = health.with_fault(2, parse_fault(rsm.thrusters, 'bow_vertical', 'stuck'), 0, 1)
    assert thruster_health_states(health, 4) == ['dead', 'weak', 'stuck', 'ok']
    shapes = vehicle_shapes(rsm, np.zeros(6), np.zeros(4), np.zeros(4), np.zeros(4), health)
    colours = {s.id: s.color for s in shapes if s.ns == 'thrust'}
    assert [colours[i] for i in range(4)] == [HEALTH_COLORS[k] for k in
                                              ('dead', 'weak', 'stuck', 'ok')]
    assert {s.ns for s in shapes} == {'hull', 'thruster', 'thrust', 'thruster_label'}


def test_the_mission_structure_of_the_shipped_mission():
    mission = load_mission(REPO / 'config' / 'missions' / 'tidal_turbine.yaml')
    shapes = mission_shapes(mission.tasks, mission.turbine, active=1)
    by = {(s.ns, s.id): s for s in shapes}
    rim = by[('turbine', 0)].points
    hub = np.array(mission.turbine['hub'])
    assert np.linalg.norm(rim - hub, axis=1) == pytest.approx(
        np.full(len(rim), mission.turbine['rotor_radius']))
    assert np.allclose(rim[:, 0], hub[0])  # the rotor disc faces the flow (axis north)
    tower = by[('turbine', 3)]
    assert tower.scale[2] == pytest.approx(mission.turbine['seabed_depth'] - hub[2])
    for i, task in enumerate(mission.tasks):
        line = by[('task_reference', i)].points
        assert line[0] == pytest.approx(task.start_pose()[:3])
        assert line[-1] == pytest.approx(task.end_pose()[:3])
    assert by[('task_reference', 1)].color != by[('task_reference', 0)].color  # the active one
    assert len(by[('waypoints', 0)].points) == 2 * len(mission.tasks) + 1  # + survey centre
    assert turbine_shapes({}) == []


def test_the_trail_keeps_its_spacing_and_its_bound():
    trail = Trail(spacing=0.1, limit=50)
    for x in np.arange(0.0, 1.0, 0.01):
        trail.add([x, 0.0, 0.0])
    assert len(trail.points) == 10
    assert np.all(np.diff(trail.points[:, 0]) >= 0.1 - 1e-12)
    for x in np.arange(1.0, 100.0, 0.05):
        trail.add([x, 0.0, 0.0])
        assert len(trail.points) <= 50
    assert trail.points[0, 0] == 0.0 and trail.points[-1, 0] > 95.0  # the whole path, coarser
    assert trail.shape().kind == 'line_strip'
    trail.clear()
    assert trail.points.shape == (0, 3)
    with pytest.raises(ValueError, match='^spacing: must be > 0 m, got 0'):
        Trail(spacing=0)


def test_the_trail_counts_what_drops_points():
    # A viewer's copy grown point by point stays the trail until a generation passes.
    trail = Trail(spacing=0.1, limit=8)
    copy, generation = [], trail.generation
    for x in np.arange(0.0, 3.0, 0.05):
        if trail.add([x, 0.0, 0.0]):
            if trail.generation == generation:
                copy.append(x)
            else:
                copy, generation = list(trail.points[:, 0]), trail.generation
        assert trail.points[:, 0] == pytest.approx(copy)
    assert generation >= 2  # it decimated, and each time said so
    trail.clear()
    assert trail.generation == generation + 1
