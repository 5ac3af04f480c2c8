"""Fast-tier tests of the 6-DOF plant: physics invariants and numpy/compiled agreement.

What is tested and why
----------------------
* Kinematics (``math3d``): R(Θ) is a proper rotation built as R_z(ψ) R_y(θ) R_x(φ)
  (Fossen 2011, eq. 2.18), T(Θ) has the known inverse (eq. 2.29), and the pair is
  consistent: Ṙ = R S(ω) when Θ̇ = T(Θ) ω. A wrong sign or convention in any of
  them breaks one of these identities.
* Coriolis and restoring terms against independent formulas: C(ν) is
  skew-symmetric (νᵀCν = 0, the property that conserves energy), C_RB(ν)ν equals
  the Newton-Euler rigid-body terms, C_A(ν)ν the Kirchhoff terms, and g(η) the
  weight and buoyancy vectors rotated into the body (eq. 4.6).
* Energy: with damping, restoring and thrust off, ½νᵀMν is a first integral of
  the equations of motion (Kirchhoff's equations for body plus fluid); with the
  restoring forces on, kinetic plus potential energy is; with damping on, energy
  only decreases. These hold only if M, C and g are mutually consistent, which
  a per-term unit test cannot show.
* The compiled kernels (``kernels.model_forces``, ``plant_derivative``,
  ``computed_torque``) reproduce the numpy reference (``vehicle``, ``control``)
  on random states, including a general CG/CB offset so every term is exercised.
* Computed torque: on the exact model (and with the current known), the law
  makes the tracking point's pose acceleration equal η̈_d + K_d ė + K_p e
  (seed paper, Section 3).
* Ocean current: the plant is Galilean invariant (a run in a uniform current is
  the still-water run seen from a frame moving with the water).
* Steady surge of the RSM under constant stern thrust matches the analytic root
  of the damping law.

No ROS is imported. Random inputs come from seeded generators.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from auv_reconfig.core import control, kernels, math3d, packs
from auv_reconfig.core.thrusters import control_matrix
from auv_reconfig.core.vehicle import load_vehicle

REPO_ROOT = Path(__file__).resolve().parent.parent
VEHICLE_DIR = REPO_ROOT / "config" / "vehicles"
VEHICLE_NAMES = ("rsm", "bluerov2_heavy")
# A CG/CB pair off every axis: the shipped vehicles have CG and CB on the z axis,
# which zeroes many terms of C_RB and g(η) and would let errors in them hide.
GENERIC_R_G = np.array([0.03, -0.02, 0.07])  # m
GENERIC_R_B = np.array([-0.01, 0.015, -0.01])  # m


@pytest.fixture(scope="module")
def vehicles():
    """The shipped vehicles, by file stem."""
    return {name: load_vehicle(VEHICLE_DIR / f"{name}.yaml") for name in VEHICLE_NAMES}


def _generic(vehicle):
    """``vehicle`` with its CG and CB moved off the z axis."""
    return replace(vehicle, r_g=GENERIC_R_G.copy(), r_b=GENERIC_R_B.copy())


def _conservative(vehicle, r_g):
    """``vehicle`` without damping and with g(η) ≡ 0 (B = W and r_b = r_g)."""
    return replace(vehicle, d_lin=np.zeros(6), d_quad=np.zeros(6), r_g=np.array(r_g, float),
                   r_b=np.array(r_g, float), volume=vehicle.m / vehicle.rho)


def _p(params):
    """The PlantParams fields the plant kernels take, in their order (after the wrench)."""
    return (params.Minv, params.Io, params.added_mass, params.d_lin, params.d_quad,
            params.r_g, params.r_b, params.m, params.W, params.B)


def _model_forces_kernel(params, eta, nu):
    """kernels.forces: C(ν)ν + D(ν)ν + g(η) as a (6,) array."""
    c = np.cos(eta[3:5])
    s = np.sin(eta[3:5])
    p = params
    return np.array(kernels.forces(c[0], s[0], c[1], s[1], *np.asarray(nu, dtype=float), p.Io,
                                   p.added_mass, p.d_lin, p.d_quad, p.r_g, p.r_b, p.m, p.W,
                                   p.B))


def _computed_torque_kernel(params, eta, nu, ref_p, ref_v, ref_a, kp, kd, r_p, v_c, w=None):
    """kernels.computed_torque as a plain function returning (τ_d, e)."""
    c = np.ascontiguousarray
    tau, err = np.empty(6), np.empty(6)
    p = params
    kernels.computed_torque(c(eta, dtype=float), c(nu, dtype=float), c(ref_p), c(ref_v),
                            c(ref_a), c(kp), c(kd), np.zeros(6) if w is None else c(w), c(r_p),
                            c(v_c, dtype=float), p.M, p.Io, p.added_mass, p.d_lin, p.d_quad,
                            p.r_g, p.r_b, p.m, p.W, p.B, tau, err, np.zeros((3, 3)),
                            np.zeros(6), np.zeros(6), np.zeros((2, 3)), np.zeros(6))
    return tau, err


class KernelPlant:
    """One vehicle stepped by the compiled kernels (state (η, ν, T)), scratch made once."""

    def __init__(self, vehicle, azimuth=None, elevation=None, Bm=None):  # noqa: N803
        self.params = packs.plant_params(vehicle)
        self.tau_t = vehicle.thrusters.time_constant
        n = vehicle.thrusters.n
        if Bm is None:
            azimuth = np.zeros(n) if azimuth is None else azimuth
            elevation = np.zeros(n) if elevation is None else elevation
            Bm = control_matrix(vehicle.thrusters.positions, azimuth, elevation)  # noqa: N806
        self.Bm = np.ascontiguousarray(Bm, dtype=float)
        self.n = self.Bm.shape[1]
        self._scratch = [np.zeros(12) for _ in range(5)] + [np.zeros(6) for _ in range(3)]

    def state(self, eta=None, nu=None, thrust=None):
        """Full kernel state (η, ν, T) with zeros where not given."""
        x = np.zeros(12 + self.n)
        if eta is not None:
            x[:6] = eta
        if nu is not None:
            x[6:12] = nu
        if thrust is not None:
            x[12:] = thrust
        return x

    def step(self, x, u_cmd, v_c, dt):
        """Advance ``x`` in place by one RK4 step, thrust by the exact lag."""
        k1, k2, k3, k4, xt, tau0, taua, tau = self._scratch
        u = np.ascontiguousarray(u_cmd, dtype=float)
        eff = np.ones(self.n)
        e_half, e_full = np.exp(-0.5 * dt / self.tau_t), np.exp(-dt / self.tau_t)
        body, thrust = x[:12], x[12:]
        kernels.thrust_wrenches(self.Bm, thrust, u, eff, self.n, tau0, taua)
        kernels.rk4_step(body, tau0, taua, e_half, e_full, np.ascontiguousarray(v_c, float),
                         dt, *_p(self.params), k1, k2, k3, k4, xt, tau)
        kernels.lag_thrust(thrust, u, eff, e_full, self.n)

    def derivative(self, x, u_cmd, v_c):
        """ẋ of (η, ν) from ``kernels.plant_derivative`` under τ = B T; the lag's Ṫ appended."""
        xdot = np.empty(12)
        tau = self.Bm @ x[12:]
        kernels.plant_derivative(np.ascontiguousarray(x[:12]), tau,
                                 np.ascontiguousarray(v_c, dtype=float), *_p(self.params),
                                 xdot)
        return np.r_[xdot, (np.asarray(u_cmd, float) - x[12:]) / self.tau_t]


def _random_state(rng, angle=1.0, speed=1.0):
    """Random (η, ν); |θ| < 1.2 rad keeps T(Θ) well away from its singularity."""
    eta = np.r_[rng.uniform(-5, 5, 3), rng.uniform(-angle, angle, 2).clip(-1.2, 1.2),
                rng.uniform(-np.pi, np.pi)]
    nu = rng.uniform(-speed, speed, 6)
    return eta, nu


def _kinetic(vehicle, nu):
    return 0.5 * nu @ vehicle.M @ nu


def _potential(vehicle, eta):
    """Gravity plus buoyancy potential, J (NED: z down, so weight lowers it going down)."""
    R = math3d.Rzyx(*eta[3:])  # noqa: N806
    z_g = eta[2] + (R @ vehicle.r_g)[2]
    z_b = eta[2] + (R @ vehicle.r_b)[2]
    return -vehicle.W * z_g + vehicle.B * z_b


def _rk4_numpy(vehicle, eta, nu, dt, steps):
    """RK4 of ``vehicle.dynamics`` with zero thrust and current; returns ν after each step."""
    x = np.r_[eta, nu]
    tau = np.zeros(6)

    def f(s):
        return np.concatenate(vehicle.dynamics(s[:6], s[6:], tau))

    out = []
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


# -- kinematics ---------------------------------------------------------------

def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_rzyx_is_a_proper_rotation_in_zyx_order():
    """R(Θ) is orthonormal, det +1, and equals R_z(ψ) R_y(θ) R_x(φ)."""
    rng = np.random.default_rng(10)
    for phi, theta, psi in rng.uniform(-np.pi, np.pi, (50, 3)):
        R = math3d.Rzyx(phi, theta, psi)  # noqa: N806
        # Products of unit-size entries: round-off is a few ulp.
        assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        assert_allclose(R, _rz(psi) @ _ry(theta) @ _rx(phi), atol=1e-14)


def test_tzyx_times_its_inverse_is_identity():
    """T(Θ) T⁻¹(Θ) = I with T⁻¹ = [[1, 0, −sθ], [0, cφ, cθ sφ], [0, −sφ, cθ cφ]] (eq. 2.29)."""
    rng = np.random.default_rng(11)
    for phi, theta in zip(rng.uniform(-np.pi, np.pi, 50), rng.uniform(-1.3, 1.3, 50),
                          strict=True):
        cphi, sphi, cth, sth = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        t_inv = np.array([[1, 0, -sth], [0, cphi, cth * sphi], [0, -sphi, cth * cphi]])
        # Entries grow like 1/cos θ ≤ 4: a few ulp of that.
        assert_allclose(math3d.Tzyx(phi, theta) @ t_inv, np.eye(3), atol=1e-13)
        assert_allclose(t_inv @ math3d.Tzyx(phi, theta), np.eye(3), atol=1e-13)


def test_euler_rates_and_rotation_are_consistent():
    """Moving Θ along Θ̇ = T(Θ) ω rotates R as Ṙ = R S(ω) (body angular velocity ω)."""
    rng = np.random.default_rng(12)
    h = 1e-6
    for _ in range(20):
        angles = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)]
        w = rng.uniform(-1, 1, 3)
        rate = math3d.Tzyx(angles[0], angles[1]) @ w
        r_dot = (math3d.Rzyx(*(angles + h * rate)) - math3d.Rzyx(*(angles - h * rate))) / (2 * h)
        # Central difference: truncation ~h² and round-off ~1e-16 / h = 1e-10.
        assert_allclose(r_dot, math3d.Rzyx(*angles) @ math3d.Smtrx(w), atol=1e-8)


def test_j_is_block_diagonal_r_and_t():
    """J(η) = diag(R(Θ), T(Θ)) (eq. 2.40)."""
    eta = np.array([1.0, -2.0, 3.0, 0.3, -0.4, 2.0])
    J = math3d.J(eta)  # noqa: N806
    assert_allclose(J[:3, :3], math3d.Rzyx(*eta[3:]), atol=0)
    assert_allclose(J[3:, 3:], math3d.Tzyx(eta[3], eta[4]), atol=0)
    assert not np.any(J[:3, 3:]) and not np.any(J[3:, :3])


def test_smtrx_is_the_cross_product_and_wrap_angle_range():
    """S(a) b = a × b; wrap_angle lands in [−π, π) and is 2π-periodic."""
    rng = np.random.default_rng(13)
    a, b = rng.normal(size=(2, 3))
    assert_allclose(math3d.Smtrx(a) @ b, np.cross(a, b), atol=1e-15)
    angles = rng.uniform(-50, 50, 1000)
    wrapped = math3d.wrap_angle(angles)
    assert np.all(wrapped >= -np.pi) and np.all(wrapped < np.pi)
    assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)
    assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)


# -- model terms against independent formulas -------------------------------

@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_mass_matrix_is_rigid_body_about_the_origin_plus_added_mass(vehicles, name):
    """M = M_RB + M_A, M_RB from the CG offset and the parallel-axis theorem (eq. 3.44).

    The energy tests cannot see a wrong inertia (any symmetric M conserves its own
    kinetic energy), so M is checked here against I_o = I_g + m(|r_g|² I − r_g r_gᵀ).
    """
    vehicle = _generic(vehicles[name])
    m, r = vehicle.m, vehicle.r_g
    i_o = np.diag(vehicle.inertia) + m * (r @ r * np.eye(3) - np.outer(r, r))
    s = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    expected = np.block([[m * np.eye(3), -m * s], [m * s, i_o]]) + np.diag(vehicle.added_mass)
    assert_allclose(vehicle.I_o, i_o, atol=1e-14 * m)
    assert_allclose(vehicle.M, expected, atol=1e-14 * m)
    assert np.all(np.linalg.eigvalsh(vehicle.M) > 0)
    # A unit force at the CG accelerates the rigid body without rotating it.
    rb = vehicle.M_RB
    f = np.r_[1.0, 0.0, 0.0, np.cross(r, [1.0, 0.0, 0.0])]
    acc = np.linalg.solve(rb, f)
    assert_allclose(acc[3:], 0.0, atol=1e-14)
    assert_allclose(acc[:3] + np.cross(acc[3:], r), [1.0 / m, 0, 0], atol=1e-14)


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_coriolis_is_skew_symmetric(vehicles, name):
    """νᵀ C(ν) ν = 0 and C(ν) = −C(ν)ᵀ for random ν (shipped and off-axis CG)."""
    rng = np.random.default_rng(20)
    for vehicle in (vehicles[name], _generic(vehicles[name])):
        for _ in range(20):
            nu = rng.uniform(-2, 2, 6)
            C = vehicle.C(nu)  # noqa: N806
            scale = np.abs(C).max() * np.abs(nu).max() ** 2
            assert abs(nu @ C @ nu) <= 1e-13 * scale
            assert_allclose(C, -C.T, atol=1e-13 * np.abs(C).max())


def test_m2c_is_skew_symmetric_for_any_symmetric_mass():
    """The Kirchhoff C(ν) of a random symmetric M is skew-symmetric (eq. 3.46)."""
    rng = np.random.default_rng(21)
    for _ in range(20):
        a = rng.normal(size=(6, 6))
        M = a @ a.T + 6 * np.eye(6)  # noqa: N806
        nu = rng.normal(size=6)
        C = math3d.m2c(M, nu)  # noqa: N806
        assert_allclose(C, -C.T, atol=1e-13 * np.abs(C).max())


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_rigid_body_and_added_mass_coriolis_match_newton_euler(vehicles, name):
    """C_RB(ν)ν and C_A(ν)ν equal the Newton-Euler and Kirchhoff vectors written with ×.

    Rigid body about the origin with CG at r_g: forces m(ω × v + ω × (ω × r_g)),
    moments m r_g × (ω × v) + ω × I_o ω. Added mass A = diag(M_A) = (A1, A2):
    forces ω × A1 v, moments v × A1 v + ω × A2 ω.
    """
    rng = np.random.default_rng(22)
    vehicle = _generic(vehicles[name])
    m, r_g, i_o = vehicle.m, vehicle.r_g, vehicle.I_o
    a1, a2 = vehicle.added_mass[:3], vehicle.added_mass[3:]
    for _ in range(20):
        nu = rng.uniform(-2, 2, 6)
        v, w = nu[:3], nu[3:]
        rb = np.r_[m * (np.cross(w, v) + np.cross(w, np.cross(w, r_g))),
                   m * np.cross(r_g, np.cross(w, v)) + np.cross(w, i_o @ w)]
        am = np.r_[np.cross(w, a1 * v), np.cross(v, a1 * v) + np.cross(w, a2 * w)]
        scale = 1e-13 * (np.abs(rb).max() + np.abs(am).max())
        assert_allclose(vehicle.C_RB(nu) @ nu, rb, atol=scale)
        assert_allclose(vehicle.C(nu) @ nu, rb + am, atol=scale)


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_restoring_forces_are_rotated_weight_and_buoyancy(vehicles, name):
    """g(η) = −[f_g + f_b; r_g × f_g + r_b × f_b], f_g = Rᵀ(0, 0, W), f_b = −Rᵀ(0, 0, B)."""
    rng = np.random.default_rng(23)
    vehicle = _generic(vehicles[name])
    for _ in range(20):
        eta, _ = _random_state(rng, angle=1.5)
        R = math3d.Rzyx(*eta[3:])  # noqa: N806
        f_g = R.T @ [0.0, 0.0, vehicle.W]
        f_b = -R.T @ [0.0, 0.0, vehicle.B]
        expected = -np.r_[f_g + f_b, np.cross(vehicle.r_g, f_g) + np.cross(vehicle.r_b, f_b)]
        assert_allclose(vehicle.g_eta(eta), expected, atol=1e-12 * vehicle.W)


# -- energy ---------------------------------------------------------------

@pytest.mark.parametrize("name", VEHICLE_NAMES)
@pytest.mark.parametrize("r_g", [None, GENERIC_R_G], ids=["shipped_cg", "offaxis_cg"])
def test_kinetic_energy_is_conserved_by_the_compiled_plant(vehicles, name, r_g):
    """½νᵀMν stays constant over 2000 RK4 steps when damping, g(η) and thrust are off.

    RK4's energy error per unit time is O(dt⁴); at dt = 0.01 s over 20 s it is
    measured below 1e-8 relative, so 1e-6 leaves margin while a C(ν) that is not
    skew-symmetric changes the energy at O(1) rates.
    """
    vehicle = vehicles[name]
    vehicle = _conservative(vehicle, vehicle.r_g if r_g is None else r_g)
    assert vehicle.B == pytest.approx(vehicle.W, rel=1e-12)
    plant = KernelPlant(vehicle)
    rng = np.random.default_rng(30)
    nu0 = rng.uniform(-0.5, 0.5, 6)
    x = plant.state(eta=np.r_[0.0, 0.0, 0.0, rng.uniform(-0.5, 0.5, 3)], nu=nu0)
    e0 = _kinetic(vehicle, nu0)
    zero_u, zero_c = np.zeros(plant.n), np.zeros(3)
    drift = 0.0
    for _ in range(2000):
        plant.step(x, zero_u, zero_c, 0.01)
        drift = max(drift, abs(_kinetic(vehicle, x[6:12]) - e0) / e0)
    assert drift < 1e-6
    # The test means something only if energy was exchanged between DOF.
    assert np.abs(x[6:12] - nu0).max() > 0.05


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_kinetic_energy_is_conserved_by_the_numpy_model(vehicles, name):
    """Same invariant through ``Vehicle.dynamics`` (numpy) for 300 RK4 steps."""
    vehicle = _conservative(vehicles[name], GENERIC_R_G)
    rng = np.random.default_rng(31)
    nu0 = rng.uniform(-0.5, 0.5, 6)
    traj = _rk4_numpy(vehicle, np.r_[0.0, 0.0, 0.0, 0.2, -0.1, 0.5], nu0, 0.01, 300)
    e = np.array([_kinetic(vehicle, s[6:]) for s in traj])
    e0 = _kinetic(vehicle, nu0)
    assert np.abs(e - e0).max() / e0 < 1e-6
    assert np.abs(traj[-1, 6:] - nu0).max() > 0.01


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_kinetic_plus_potential_energy_is_conserved_with_restoring(vehicles, name):
    """With CG ≠ CB (a pendulum) and no damping, ½νᵀMν + U(η) is constant.

    B = W keeps the motion bounded; U = −W z_G + B z_B (NED). A sign or lever-arm
    error in g(η) makes the restoring forces non-conservative and breaks this.
    Tolerance: relative to the largest kinetic energy reached, RK4 at dt = 0.01 s.
    """
    vehicle = replace(vehicles[name], d_lin=np.zeros(6), d_quad=np.zeros(6),
                      r_g=GENERIC_R_G.copy(), r_b=GENERIC_R_B.copy(),
                      volume=vehicles[name].m / vehicles[name].rho)
    plant = KernelPlant(vehicle)
    rng = np.random.default_rng(32)
    x = plant.state(eta=np.r_[0.0, 0.0, 0.0, rng.uniform(-0.5, 0.5, 3)],
                    nu=rng.uniform(-0.3, 0.3, 6))
    e0 = _kinetic(vehicle, x[6:12]) + _potential(vehicle, x[:6])
    zero_u, zero_c = np.zeros(plant.n), np.zeros(3)
    worst, k_max = 0.0, _kinetic(vehicle, x[6:12])
    for _ in range(2000):
        plant.step(x, zero_u, zero_c, 0.01)
        k = _kinetic(vehicle, x[6:12])
        k_max = max(k_max, k)
        worst = max(worst, abs(k + _potential(vehicle, x[:6]) - e0))
    assert worst < 1e-6 * k_max


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_damping_only_removes_energy(vehicles, name):
    """With damping on and g(η) off, ½νᵀMν never grows from one step to the next."""
    vehicle = replace(_conservative(vehicles[name], vehicles[name].r_g),
                      d_lin=vehicles[name].d_lin, d_quad=vehicles[name].d_quad)
    plant = KernelPlant(vehicle)
    x = plant.state(nu=np.array([0.8, -0.5, 0.3, 0.6, -0.4, 0.7]))
    zero_u, zero_c = np.zeros(plant.n), np.zeros(3)
    energies = [_kinetic(vehicle, x[6:12])]
    for _ in range(500):
        plant.step(x, zero_u, zero_c, 0.01)
        energies.append(_kinetic(vehicle, x[6:12]))
    energies = np.array(energies)
    assert np.all(np.diff(energies) <= 1e-12 * energies[0])
    assert energies[-1] < 0.5 * energies[0]


# -- compiled kernels against the numpy reference ---------------------------

@pytest.mark.parametrize("name", VEHICLE_NAMES)
@pytest.mark.parametrize("generic", [False, True], ids=["shipped", "offaxis_cg_cb"])
def test_model_forces_kernel_matches_numpy(vehicles, name, generic):
    """kernels.model_forces = C(ν)ν + D(ν)ν + g(η) (round-off level agreement)."""
    vehicle = _generic(vehicles[name]) if generic else vehicles[name]
    pack = packs.plant_params(vehicle)
    rng = np.random.default_rng(40)
    for _ in range(30):
        eta, nu = _random_state(rng, angle=1.5, speed=2.0)
        out = _model_forces_kernel(pack, eta, nu)
        expected = vehicle.C(nu) @ nu + vehicle.D(nu) @ nu + vehicle.g_eta(eta)
        assert_allclose(out, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("name", VEHICLE_NAMES)
@pytest.mark.parametrize("generic", [False, True], ids=["shipped", "offaxis_cg_cb"])
def test_plant_derivative_kernel_matches_numpy(vehicles, name, generic):
    """kernels.plant_derivative = (J(η)ν, Vehicle.dynamics) under τ = B T, with a current."""
    vehicle = _generic(vehicles[name]) if generic else vehicles[name]
    rng = np.random.default_rng(41)
    n = vehicle.thrusters.n
    for _ in range(30):
        az, el = rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n)
        plant = KernelPlant(vehicle, az, el)
        eta, nu = _random_state(rng, angle=1.2, speed=1.5)
        thrust, u_cmd = rng.uniform(-30, 40, n), rng.uniform(-30, 40, n)
        v_c = rng.uniform(-0.5, 0.5, 3)
        xdot = plant.derivative(plant.state(eta, nu, thrust), u_cmd, v_c)
        eta_dot, nu_dot = vehicle.dynamics(eta, nu, plant.Bm @ thrust, v_c)
        assert_allclose(xdot[:6], eta_dot, atol=1e-12 * max(1.0, np.abs(eta_dot).max()))
        assert_allclose(xdot[6:12], nu_dot, atol=1e-12 * max(1.0, np.abs(nu_dot).max()))


@pytest.mark.parametrize("name", VEHICLE_NAMES)
@pytest.mark.parametrize("generic", [False, True], ids=["shipped", "offaxis_cg_cb"])
def test_computed_torque_kernel_matches_numpy(vehicles, name, generic):
    """kernels.computed_torque (closed-form Ṫ) = control.computed_torque (central-difference Ṫ).

    Random states, references, gains, tracking point and current estimate.
    The numpy Ṫ has error ~ε/h ≈ 1e-9 relative (h = 1e-7); measured agreement is
    ~1e-10, so 1e-6 relative still catches any wrong term of the closed form.
    """
    vehicle = _generic(vehicles[name]) if generic else vehicles[name]
    pack = packs.plant_params(vehicle)
    rng = np.random.default_rng(42)
    for _ in range(30):
        eta, nu = _random_state(rng, angle=1.0, speed=1.0)
        ref_p = eta + rng.uniform(-1, 1, 6)
        ref_p[5] += rng.choice([-2, 0, 2]) * np.pi  # yaw error must be wrapped
        ref_v, ref_a = rng.uniform(-1, 1, 6), rng.uniform(-0.5, 0.5, 6)
        kp, kd = rng.uniform(0.05, 3.0, 6), rng.uniform(0.2, 5.0, 6)
        r_p = rng.uniform(-0.5, 0.5, 3)
        v_c = rng.uniform(-0.5, 0.5, 3)  # the controller's current estimate
        tau, err = _computed_torque_kernel(pack, eta, nu, ref_p, ref_v, ref_a, kp, kd, r_p,
                                           v_c)
        tau_np, err_np = control.computed_torque(vehicle, eta, nu, ref_p, ref_v, ref_a, kp,
                                                 kd, r_p, v_c)
        assert_allclose(tau, tau_np, atol=1e-6 * np.abs(tau_np).max())
        assert_allclose(err, err_np, atol=1e-12)
        assert np.all(np.abs(err[3:]) <= np.pi)


# -- computed torque drives the tracking point as designed -------------------

def _tracking_point_acceleration(eta, nu, eta_dot, nu_dot, r_p, h=1e-6):
    """η̈_p by central differences of the tracking-point rate along the state derivative."""
    _, up = control.tracking_point_pose(eta + h * eta_dot, nu + h * nu_dot, r_p)
    _, down = control.tracking_point_pose(eta - h * eta_dot, nu - h * nu_dot, r_p)
    return (up - down) / (2 * h)


@pytest.mark.parametrize("name", VEHICLE_NAMES)
@pytest.mark.parametrize("current", [False, True], ids=["still_water", "known_current"])
def test_computed_torque_gives_the_designed_tracking_point_acceleration(vehicles, name,
                                                                        current):
    """Plant(τ_d) gives η̈_p = η̈_d + K_d ė + K_p e at a tracking point r_p ≠ 0.

    Checked with the numpy plant (``Vehicle.dynamics``) and with the compiled
    plant (B = I, thrust state = τ_d), in still water and in a current the
    controller knows (its estimate equals the plant's current). Finite-difference
    error of η̈_p is ~1e-10 (h = 1e-6); 1e-6 absolute on accelerations of O(1) is
    a wide margin, while dropping any of the ω × terms of v̇* (or the ω × ν_c
    term of the current) gives errors of O(0.1).
    """
    vehicle = _generic(vehicles[name])
    plant = KernelPlant(vehicle, Bm=np.eye(6))
    rng = np.random.default_rng(50)
    for _ in range(20):
        eta, nu = _random_state(rng, angle=0.8, speed=1.0)
        r_p = rng.uniform(-0.5, 0.5, 3)
        ref_p = eta + rng.uniform(-1, 1, 6)
        ref_v, ref_a = rng.uniform(-1, 1, 6), rng.uniform(-0.5, 0.5, 6)
        kp, kd = rng.uniform(0.05, 3.0, 6), rng.uniform(0.2, 5.0, 6)
        v_c = rng.uniform(-0.5, 0.5, 3) if current else np.zeros(3)
        tau_d, e = control.computed_torque(vehicle, eta, nu, ref_p, ref_v, ref_a, kp, kd, r_p,
                                           v_c)
        _, rate = control.tracking_point_pose(eta, nu, r_p)
        designed = ref_a + kd * (ref_v - rate) + kp * e
        eta_dot, nu_dot = vehicle.dynamics(eta, nu, tau_d, v_c)
        got = _tracking_point_acceleration(eta, nu, eta_dot, nu_dot, r_p)
        assert_allclose(got, designed, atol=1e-6)
        xdot = plant.derivative(plant.state(eta, nu, tau_d), tau_d, v_c)
        got_kernel = _tracking_point_acceleration(eta, nu, xdot[:6], xdot[6:12], r_p)
        assert_allclose(got_kernel, designed, atol=1e-6)


def test_tracking_point_pose_is_the_body_point_in_ned():
    """η_p = (p + R r_p, Θ) and its rate is the NED velocity of that body point."""
    rng = np.random.default_rng(51)
    eta, nu = _random_state(rng)
    r_p = np.array([0.4, -0.2, 0.1])
    pose, rate = control.tracking_point_pose(eta, nu, r_p)
    R = math3d.Rzyx(*eta[3:])  # noqa: N806
    assert_allclose(pose, np.r_[eta[:3] + R @ r_p, eta[3:]], atol=1e-14)
    h = 1e-6
    eta_dot = math3d.J(eta) @ nu
    numeric = (control.tracking_point_pose(eta + h * eta_dot, nu, r_p)[0]
               - control.tracking_point_pose(eta - h * eta_dot, nu, r_p)[0]) / (2 * h)
    assert_allclose(rate, numeric, atol=1e-8)


# -- ocean current --------------------------------------------------------------

@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_plant_in_a_uniform_current_is_galilean_invariant(vehicles, name):
    """Current v_c: η(t) = η_still(t) + (v_c t, 0) and ν(t) − Rᵀv_c = ν_still(t).

    A run in still water from ν_r0 and a run in the current from ν_r0 + Rᵀv_c
    describe the same motion seen from two inertial frames. A wrong sign of the
    −ω × ν_c correction, or a current applied to the angular rates, breaks it.
    Both runs are RK4 at dt = 0.01 s; their difference is integration error
    (measured < 1e-8), tolerance 1e-7, while the current moves the vehicle 3.7 m.
    """
    vehicle = vehicles[name]
    plant = KernelPlant(vehicle)
    rng = np.random.default_rng(60)
    v_c = np.array([0.3, -0.2, 0.1])
    eta0 = np.r_[0.0, 0.0, 5.0, rng.uniform(-0.3, 0.3, 3)]
    nu_r0 = rng.uniform(-0.5, 0.5, 6)
    still = plant.state(eta0, nu_r0)
    moving = plant.state(eta0, nu_r0 + np.r_[math3d.Rzyx(*eta0[3:]).T @ v_c, 0, 0, 0])
    zero_u, zero_c = np.zeros(plant.n), np.zeros(3)
    steps, dt = 1000, 0.01
    for _ in range(steps):
        plant.step(still, zero_u, zero_c, dt)
        plant.step(moving, zero_u, v_c, dt)
    assert_allclose(moving[:3] - v_c * steps * dt, still[:3], atol=1e-7)
    assert_allclose(moving[3:6], still[3:6], atol=1e-7)
    nu_r = moving[6:12] - np.r_[math3d.Rzyx(*moving[3:6]).T @ v_c, 0, 0, 0]
    assert_allclose(nu_r, still[6:12], atol=1e-7)


# -- steady surge -----------------------------------------------------------

def test_rsm_steady_surge_speed_matches_the_damping_law(vehicles):
    """RSM ``rsm_fixed``, stern pair at T = 10 N each: d_lin u + d_quad u² = 2T at steady state.

    Made clean: neutral buoyancy (B = W) so the vehicle neither rises nor feels a
    Munk pitch moment from heave; with CB above CG at zero attitude pure surge is
    then an exact solution. T = 10 N gives u ≈ 0.81 m/s, below the speed at which
    the Munk moment (Z_ẇ − X_u̇) u² θ outgrows the restoring z_g W θ
    (u ≈ 0.93 m/s), so the pitch mode stays stable. Surge time constant is
    ~1.5 s; 60 s settles to far below 1e-6, the tolerance asked is 1e-3.
    """
    vehicle = vehicles["rsm"]
    vehicle = replace(vehicle, volume=vehicle.m / vehicle.rho)
    config = vehicle.configuration("rsm_fixed")
    plant = KernelPlant(vehicle, config.azimuth, config.elevation)
    # The stern pair must push along +x with no moment about y: that is the premise.
    assert_allclose(plant.Bm[:, 0], [1, 0, 0, 0, 0, 0.2], atol=1e-12)
    assert_allclose(plant.Bm[:, 1], [1, 0, 0, 0, 0, -0.2], atol=1e-12)
    thrust = 10.0
    u_cmd = np.array([thrust, thrust, 0.0, 0.0])
    x = plant.state()
    for _ in range(3000):
        plant.step(x, u_cmd, np.zeros(3), 0.02)
    a, b = vehicle.d_quad[0], vehicle.d_lin[0]
    u_steady = (-b + np.sqrt(b * b + 8.0 * a * thrust)) / (2.0 * a)
    assert x[6] == pytest.approx(u_steady, rel=1e-3)
    assert_allclose(x[12:], u_cmd, rtol=1e-9)  # the thrust lag has settled
    # At steady state nothing couples out of surge: sway, heave, rates and attitude
    # are back to zero. (Depth is not: while accelerating, the thrust line 8 cm above
    # the CG pitches the hull briefly and it changes depth by a few cm; physical.)
    assert np.abs(x[7:12]).max() < 1e-6
    assert np.abs(x[[1, 3, 4, 5]]).max() < 1e-6
    assert x[0] > 0.9 * u_steady * 60.0  # it did travel, at close to that speed
