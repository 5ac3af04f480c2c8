"""Fast-tier tests of the thrust control matrix and of thrust allocation.

What is tested and why
----------------------
* ``thrusters.control_matrix``: every column is the wrench (f, r × f) of a unit
  thrust whose direction is built here from explicit rotations, e_x rotated by
  the elevation about body y (sign chosen so that positive elevation points to
  +z, down, as the module docstring states) and then by the azimuth about z.
  A swapped angle, a wrong sign or r × f written as f × r fails it.
* ``allocation.Allocator`` / ``kernels.allocate`` solve
  min ‖W(Bu − τ)‖² + λ‖u‖², u_min ≤ u ≤ u_max:
  (a) a wrench the BlueROV2 Heavy can produce well inside its bounds is
  produced exactly; (b) under saturation the result is the constrained optimum,
  compared with scipy's bounded least squares on the very same (regularised,
  weighted) problem, for both vehicles; (c) rank-deficient B (the RSM's fixed
  design reaches 4 of 6 DOF; two coincident thrusters) gives finite thrusts,
  the least-thrust split, the unconstrained normal equations, and no false
  saturation flag; (d) the saturated flag is set exactly when a bound is active.

No ROS is imported. Random inputs come from seeded generators.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import lsq_linear

from auv_reconfig.core import allocation, thrusters
from auv_reconfig.core.vehicle import load_vehicle

REPO_ROOT = Path(__file__).resolve().parent.parent
VEHICLE_DIR = REPO_ROOT / "config" / "vehicles"
# (vehicle file stem, configuration) pairs covering full and under-actuated designs.
CASES = [("bluerov2_heavy", "heavy"), ("rsm", "rsm_fixed"), ("rsm", "vectored_hand")]
BOUND_TOL = 1e-9  # N: a thrust this close to a bound counts as on it


@pytest.fixture(scope="module")
def vehicles():
    """The shipped vehicles, by file stem."""
    return {name: load_vehicle(VEHICLE_DIR / f"{name}.yaml")
            for name in ("rsm", "bluerov2_heavy")}


def _allocator(vehicle, config_name):
    config = vehicle.configuration(config_name)
    return allocation.Allocator(vehicle.thrusters, vehicle.allocation_weights, config.azimuth,
                                config.elevation)


def _regularisation(B, weights):  # noqa: N803
    """λ as ``allocation_matrices`` sets it: REGULARISATION × trace(BᵀW²B) / N."""
    h = B.T @ np.diag(weights**2) @ B
    return allocation.REGULARISATION * (np.trace(h) / B.shape[1] + 1e-12)


def _objective(B, weights, tau, u):  # noqa: N803
    return np.sum((weights * (B @ u - tau)) ** 2) + _regularisation(B, weights) * u @ u


def _residual(B, weights, tau, u):  # noqa: N803
    return float(np.linalg.norm(weights * (B @ u - tau)))


def _scipy_allocation(B, weights, tau, u_min, u_max):  # noqa: N803
    """The same problem as a stacked bounded least squares: [W B; √λ I] u ≈ [W τ; 0]."""
    n = B.shape[1]
    a = np.vstack([weights[:, None] * B, np.sqrt(_regularisation(B, weights)) * np.eye(n)])
    b = np.r_[weights * tau, np.zeros(n)]
    result = lsq_linear(a, b, bounds=(u_min, u_max), method="bvls", tol=1e-14)
    assert result.success
    return result.x


def _at_bound(u, u_min, u_max):
    return (u <= u_min + BOUND_TOL) | (u >= u_max - BOUND_TOL)


# -- thrust control matrix -------------------------------------------------------

def _unit_direction(azimuth, elevation):
    """e_x rotated by −β about y (so β > 0 tilts toward +z), then by α about z."""
    cb, sb = np.cos(-elevation), np.sin(-elevation)
    ca, sa = np.cos(azimuth), np.sin(azimuth)
    r_y = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    r_z = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    return r_z @ r_y @ np.array([1.0, 0.0, 0.0])


def test_control_matrix_columns_are_unit_thrust_wrenches():
    """Column i of B = (d_i, r_i × d_i) with d_i from explicit rotations, random angles."""
    rng = np.random.default_rng(100)
    n = 6
    for _ in range(20):
        positions = rng.uniform(-1, 1, (n, 3))
        az, el = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi / 2, np.pi / 2, n)
        B = thrusters.control_matrix(positions, az, el)  # noqa: N806
        assert B.shape == (6, n)
        for i in range(n):
            d = _unit_direction(az[i], el[i])
            assert_allclose(B[:3, i], d, atol=1e-14)
            assert_allclose(B[3:, i], np.cross(positions[i], d), atol=1e-14)


def test_elevation_sign_convention():
    """β = +90° points the thrust down (+z in FRD); α = +90° points it to starboard (+y)."""
    d = thrusters.directions(np.array([0.0, np.pi / 2]), np.array([np.pi / 2, 0.0]))
    assert_allclose(d, [[0, 0, 1], [0, 1, 0]], atol=1e-15)


def test_control_matrix_batches_over_configurations():
    """Angles (P, N) give B (P, 6, N), each slice equal to the single call."""
    rng = np.random.default_rng(101)
    p, n = 7, 4
    positions = rng.uniform(-1, 1, (n, 3))
    az, el = rng.uniform(-np.pi, np.pi, (p, n)), rng.uniform(-1.5, 1.5, (p, n))
    batch = thrusters.control_matrix(positions, az, el)
    assert batch.shape == (p, 6, n)
    for k in range(p):
        assert_allclose(batch[k], thrusters.control_matrix(positions, az[k], el[k]), atol=0)


def test_rsm_fixed_design_reaches_four_dof(vehicles):
    """The RSM's baseline B is rank 4 with no sway or roll row (the premise of (c))."""
    B = _allocator(vehicles["rsm"], "rsm_fixed").B  # noqa: N806
    assert np.linalg.matrix_rank(B) == 4
    assert np.abs(B[[1, 3]]).max() < 1e-15


# -- allocation -------------------------------------------------------------------

def test_feasible_wrench_is_produced_exactly_by_the_heavy(vehicles):
    """τ = B u₀ with u₀ in the inner half of the bounds: B u = τ within 1e-6 N.

    The only departure from exactness is the regularisation, λ ≈ 1e-9 of BᵀW²B,
    which biases the wrench by ~1e-9 relative (~1e-7 N here).
    """
    vehicle = vehicles["bluerov2_heavy"]
    alloc = _allocator(vehicle, "heavy")
    assert np.linalg.matrix_rank(alloc.B) == 6
    rng = np.random.default_rng(110)
    for _ in range(200):
        u0 = rng.uniform(0.5 * alloc.u_min, 0.5 * alloc.u_max)
        tau = alloc.B @ u0
        result = alloc.solve(tau)
        assert_allclose(alloc.B @ result.thrust, tau, atol=1e-6)
        assert_allclose(result.achieved, alloc.B @ result.thrust, atol=1e-12)
        assert np.all(result.thrust >= alloc.u_min) and np.all(result.thrust <= alloc.u_max)


@pytest.mark.parametrize(("vehicle_name", "config_name"), CASES)
def test_saturated_allocation_is_the_constrained_optimum(vehicles, vehicle_name, config_name):
    """Under saturation our weighted residual is no worse than scipy's (1e-6 relative).

    scipy.optimize.lsq_linear (BVLS) solves the identical regularised, weighted,
    bounded problem. The full objective, the one the allocator minimises, is
    compared too. Clipping the unconstrained solution, a wrong multiplier sign
    or an early exit of the active-set loop all lose here by percent.
    """
    vehicle = vehicles[vehicle_name]
    alloc = _allocator(vehicle, config_name)
    w = vehicle.allocation_weights
    rng = np.random.default_rng(111)
    saturated = 0
    for _ in range(150):
        tau = rng.normal(size=6) * rng.uniform(20, 300)
        result = alloc.solve(tau)
        u = result.thrust
        assert np.all(u >= alloc.u_min) and np.all(u <= alloc.u_max)
        ref = _scipy_allocation(alloc.B, w, tau, alloc.u_min, alloc.u_max)
        ours, best = _residual(alloc.B, w, tau, u), _residual(alloc.B, w, tau, ref)
        assert ours <= best * (1 + 1e-6) + 1e-9
        assert _objective(alloc.B, w, tau, u) <= _objective(alloc.B, w, tau, ref) * (1 + 1e-6)
        saturated += result.saturated
    assert saturated > 100  # the wrenches were mostly beyond capacity, as intended


def test_saturated_allocation_beats_clipping(vehicles):
    """Sanity of (b): clipping the pseudo-inverse solution is measurably worse."""
    vehicle = vehicles["bluerov2_heavy"]
    alloc = _allocator(vehicle, "heavy")
    w = vehicle.allocation_weights
    rng = np.random.default_rng(112)
    gains = []
    for _ in range(50):
        tau = rng.normal(size=6) * 150
        clipped = np.clip(alloc.Pm @ tau, alloc.u_min, alloc.u_max)
        gains.append(_residual(alloc.B, w, tau, clipped)
                     - _residual(alloc.B, w, tau, alloc.solve(tau).thrust))
    assert min(gains) >= -1e-9 and max(gains) > 1.0


@pytest.mark.parametrize("config_name", ["rsm_fixed", "vectored_hand"])
def test_underactuated_allocation_is_finite_and_optimal(vehicles, config_name):
    """RSM (4 thrusters, 6 DOF), wrenches within capacity: finite, unsaturated, optimal.

    Within bounds the answer solves the normal equations BᵀW²(Bu − τ) + λu = 0,
    and reproduces the reachable part of τ; for ``rsm_fixed`` a sway or roll
    demand cannot be met and must not disturb the other DOF.
    """
    vehicle = vehicles["rsm"]
    alloc = _allocator(vehicle, config_name)
    w = vehicle.allocation_weights
    lam = _regularisation(alloc.B, w)
    rng = np.random.default_rng(120)
    for _ in range(100):
        u0 = rng.uniform(0.3 * alloc.u_min, 0.3 * alloc.u_max)
        tau = alloc.B @ u0 + rng.normal(size=6) * 2.0  # partly unreachable
        result = alloc.solve(tau)
        u = result.thrust
        assert np.all(np.isfinite(u))
        if np.all(~_at_bound(u, alloc.u_min, alloc.u_max)):
            assert not result.saturated
            grad = alloc.B.T @ (w**2 * (alloc.B @ u - tau)) + lam * u
            assert np.abs(grad).max() <= 1e-9 * np.abs(alloc.B.T @ (w**2 * tau)).max() + 1e-12
    if config_name == "rsm_fixed":
        tau = np.array([10.0, 25.0, -8.0, 3.0, 2.0, 1.5])
        result = alloc.solve(tau)
        assert not result.saturated
        # Surge, heave, pitch and yaw are met; sway and roll are simply not produced.
        assert_allclose(result.achieved[[0, 2, 4, 5]], tau[[0, 2, 4, 5]], atol=1e-6)
        assert np.abs(result.achieved[[1, 3]]).max() < 1e-12


def _twin_thruster_allocator(vehicle):
    """The Heavy with thruster 1 moved onto thruster 0 and aimed the same way."""
    t = vehicle.thrusters
    positions = t.positions.copy()
    positions[1] = positions[0]
    twins = replace(t, positions=positions)
    config = vehicle.configuration("heavy")
    az, el = config.azimuth.copy(), config.elevation.copy()
    az[1], el[1] = az[0], el[0]
    return allocation.Allocator(twins, vehicle.allocation_weights, az, el)


def test_coincident_thrusters_share_the_thrust_equally(vehicles):
    """Two identical columns in B: finite u, equal split (least thrust), no NaN, no false flag."""
    alloc = _twin_thruster_allocator(vehicles["bluerov2_heavy"])
    assert np.linalg.matrix_rank(alloc.B) < alloc.B.shape[1]
    assert_allclose(alloc.B[:, 0], alloc.B[:, 1], atol=0)
    rng = np.random.default_rng(130)
    for _ in range(100):
        u0 = rng.uniform(0.3 * alloc.u_min, 0.3 * alloc.u_max)
        tau = alloc.B @ u0
        result = alloc.solve(tau)
        assert np.all(np.isfinite(result.thrust))
        assert not result.saturated
        # Any split u0 + u1 = s gives the same wrench; λ‖u‖² picks the even one. Only λ
        # fixes that direction, so it is resolved to ~ε·cond(H) ≈ 1e-16 · 1e9 relative.
        assert result.thrust[0] == pytest.approx(result.thrust[1], rel=1e-5, abs=1e-6)
        assert_allclose(result.achieved, tau, atol=1e-6)
    # Beyond capacity the twins saturate together, still without NaN.
    result = alloc.solve(alloc.B[:, 0] * 500.0)
    assert result.saturated and np.all(np.isfinite(result.thrust))
    assert result.thrust[0] == pytest.approx(result.thrust[1], rel=1e-5, abs=1e-6)


@pytest.mark.parametrize(("vehicle_name", "config_name"), CASES + [("twins", "heavy")])
def test_saturated_flag_means_a_bound_is_active(vehicles, vehicle_name, config_name):
    """``saturated`` is True exactly when some thrust sits on its bound, over mixed wrenches."""
    if vehicle_name == "twins":
        alloc = _twin_thruster_allocator(vehicles["bluerov2_heavy"])
    else:
        alloc = _allocator(vehicles[vehicle_name], config_name)
    rng = np.random.default_rng(140)
    flags = []
    for scale in np.geomspace(1.0, 400.0, 300):
        result = alloc.solve(rng.normal(size=6) * scale)
        active = bool(np.any(_at_bound(result.thrust, alloc.u_min, alloc.u_max)))
        assert result.saturated == active, (scale, result.thrust)
        flags.append(result.saturated)
    # Both outcomes occurred, so the equivalence was tested both ways.
    assert 20 < sum(flags) < len(flags) - 20


def test_allocator_refuses_a_non_finite_wrench(vehicles):
    """A NaN or a wrong-length wrench is a caller error, reported by name."""
    alloc = _allocator(vehicles["rsm"], "rsm_fixed")
    with pytest.raises(ValueError, match="tau_d"):
        alloc.solve([0.0, 0.0, np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="tau_d"):
        alloc.solve([1.0, 2.0, 3.0])


def test_allocator_refuses_angles_weights_and_efficiencies_of_the_wrong_size(vehicles):
    """The compiled rebuild reads N angles, 6 weights and N efficiencies: others are refused."""
    v = vehicles["rsm"]
    t = v.thrusters
    zeros = np.zeros(t.n)
    with pytest.raises(ValueError, match="weights"):
        allocation.Allocator(t, [1.0, 1.0, 1.0], zeros, zeros)
    with pytest.raises(ValueError, match="efficiency"):
        allocation.Allocator(t, v.allocation_weights, zeros, zeros, efficiency=[1.0])
    alloc = allocation.Allocator(t, v.allocation_weights, zeros, zeros)
    with pytest.raises(ValueError, match="angles"):
        alloc.set_angles(np.zeros(t.n + 1), zeros)


def test_the_compiled_rebuild_equals_the_numpy_matrices(vehicles):
    """B, Pm and H of ``set_angles`` (kernels.servo_matrices) equal the numpy formulas."""
    v = vehicles["rsm"]
    t = v.thrusters
    rng = np.random.default_rng(3)
    eff = rng.uniform(0.2, 1.0, t.n)
    az, el = rng.uniform(-1.0, 1.0, t.n), rng.uniform(-0.5, 0.5, t.n)
    alloc = allocation.Allocator(t, v.allocation_weights, az, el, efficiency=eff)
    b = thrusters.control_matrix(t.positions, az, el) * eff
    pm, h = allocation.allocation_matrices(b, v.allocation_weights)
    np.testing.assert_array_equal(alloc.B, b)
    np.testing.assert_allclose(alloc.Pm, pm, rtol=0, atol=1e-13 * np.abs(pm).max())
    np.testing.assert_allclose(alloc.H, h, rtol=1e-13)


def test_batched_allocation_matrices_match_single(vehicles):
    """allocation_matrices on a (P, 6, N) stack equals P single calls (the rollout's path)."""
    vehicle = vehicles["rsm"]
    rng = np.random.default_rng(150)
    t = vehicle.thrusters
    az = rng.uniform(t.az_min, t.az_max, (5, t.n))
    el = rng.uniform(t.el_min, t.el_max, (5, t.n))
    B = thrusters.control_matrix(t.positions, az, el)  # noqa: N806
    Pm, H = allocation.allocation_matrices(B, vehicle.allocation_weights)  # noqa: N806
    for k in range(5):
        pm_k, h_k = allocation.allocation_matrices(B[k], vehicle.allocation_weights)
        assert_allclose(Pm[k], pm_k, rtol=1e-12, atol=1e-15)
        assert_allclose(H[k], h_k, rtol=1e-14)
