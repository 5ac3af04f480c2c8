"""Fossen 6-DOF vehicle model (seed paper eqs. 1-6; Fossen 2011, eqs. 7.190-7.191).

    η̇ = J(η) ν
    M ν̇_r + C(ν_r) ν_r + D(ν_r) ν_r + g(η) = τ,     ν_r = ν − ν_c

η = (x, y, z, φ, θ, ψ) in NED [m, rad]; ν = (u, v, w, p, q, r) in body FRD
[m/s, rad/s]. M = M_RB + M_A holds the added mass; C = C_RB + C_A; D is linear
plus quadratic diagonal damping; g(η) the restoring forces of weight and
buoyancy with CG and CB offsets. A constant, irrotational ocean current v_c
(NED) enters through the relative velocity; with C_RB written independently of
linear velocity (Fossen 2011, Property 8.1) the rigid-body terms may be taken
in ν_r and ν̇ = ν̇_r + (−ω × R^T v_c, 0).

This module is the readable numpy reference of the model; ``kernels`` holds the
compiled copy of the same equations, and the tests check that both agree.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .configuration import PropulsionConfig, SearchBounds
from .math3d import J, Rzyx, Smtrx, m2c
from .schema import ConfigError, Fields, load_yaml
from .thrusters import ThrusterSet, load_thrusters
from .uncertainty import Stress, Uncertainty, load_stress, load_uncertainty

GRAVITY = 9.81  # m/s^2
RHO_SEAWATER = 1026.0  # kg/m^3
DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")
DEFAULT_INTEGRAL_LIMIT = (0.3, 0.3, 0.3, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Vehicle:
    """Rigid-body and hydrodynamic parameters of one AUV, with its thrusters.

    All vectors are in body FRD, about the body origin (CO) unless stated.
    """

    name: str
    m: float  # kg
    volume: float  # displaced volume, m^3
    r_g: np.ndarray  # CG, m
    r_b: np.ndarray  # CB, m
    inertia: np.ndarray  # (Ixx, Iyy, Izz) about the CG, kg m^2
    added_mass: np.ndarray  # diag(M_A) = −(X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ), kg and kg m^2
    d_lin: np.ndarray  # −(X_u, Y_v, Z_w, K_p, M_q, N_r), N s/m and N m s/rad
    d_quad: np.ndarray  # −(X_u|u|, ...), kg/m and kg m^2/rad^2
    thrusters: ThrusterSet
    allocation_weights: np.ndarray  # per-DOF weight of the wrench residual
    rho: float = RHO_SEAWATER
    g: float = GRAVITY
    source: str = ""
    configurations: dict[str, PropulsionConfig] = field(default_factory=dict)
    baseline: str = ""
    # Set by load_vehicle; the default {} (not a SearchBounds) only while it builds the vehicle.
    search: SearchBounds = field(default_factory=dict)  # type: ignore[assignment]
    uncertainty: Uncertainty = Uncertainty()  # how far the truth may be from this model
    stress: Stress | None = None  # plants beyond that, for testing only (None: no stress block)
    bow: np.ndarray = field(default_factory=lambda: np.zeros(3))  # body point reported too, m
    # |w| bound of the control law's integral acceleration, m/s^2 (3) and rad/s^2 (3)
    integral_limit: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_INTEGRAL_LIMIT))

    # -- derived quantities -------------------------------------------------
    @property
    def W(self) -> float:  # noqa: N802 - Fossen's symbol
        """Weight, N."""
        return self.m * self.g

    @property
    def B(self) -> float:  # noqa: N802 - Fossen's symbol
        """Buoyancy, N."""
        return self.rho * self.g * self.volume

    @property
    def I_o(self) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Inertia about the body origin, I_o = I_g − m S(r_g)² (parallel axes)."""
        S = Smtrx(self.r_g)  # noqa: N806
        return np.diag(self.inertia) - self.m * S @ S

    @property
    def M_RB(self) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Rigid-body mass matrix about the body origin (Fossen 2011, eq. 3.44)."""
        S = Smtrx(self.r_g)  # noqa: N806
        out = np.zeros((6, 6))
        out[:3, :3] = self.m * np.eye(3)
        out[:3, 3:] = -self.m * S
        out[3:, :3] = self.m * S
        out[3:, 3:] = self.I_o
        return out

    @property
    def M_A(self) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Added-mass matrix, diagonal (a body with three planes of symmetry)."""
        return np.diag(self.added_mass)

    @property
    def M(self) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Total mass matrix M_RB + M_A."""
        return self.M_RB + self.M_A

    # -- model terms (numpy reference) --------------------------------------
    def C_RB(self, nu: np.ndarray) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Rigid-body Coriolis matrix independent of linear velocity (Fossen 2011, eq. 3.60)."""
        S2 = Smtrx(nu[3:])  # noqa: N806
        Sg = Smtrx(self.r_g)  # noqa: N806
        out = np.zeros((6, 6))
        out[:3, :3] = self.m * S2
        out[:3, 3:] = -self.m * S2 @ Sg
        out[3:, :3] = self.m * Sg @ S2
        out[3:, 3:] = -Smtrx(self.I_o @ nu[3:])
        return out

    def C(self, nu: np.ndarray) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Total Coriolis-centripetal matrix C_RB(ν) + C_A(ν)."""
        return self.C_RB(nu) + m2c(self.M_A, nu)

    def D(self, nu: np.ndarray) -> np.ndarray:  # noqa: N802 - Fossen's symbol
        """Damping matrix, linear plus quadratic (diagonal)."""
        return np.diag(self.d_lin + self.d_quad * np.abs(nu))

    def g_eta(self, eta: np.ndarray) -> np.ndarray:
        """Restoring forces and moments g(η) (Fossen 2011, eq. 4.6)."""
        W, B = self.W, self.B  # noqa: N806
        xg, yg, zg = self.r_g
        xb, yb, zb = self.r_b
        sphi, cphi = np.sin(eta[3]), np.cos(eta[3])
        sth, cth = np.sin(eta[4]), np.cos(eta[4])
        return np.array([
            (W - B) * sth,
            -(W - B) * cth * sphi,
            -(W - B) * cth * cphi,
            -(yg * W - yb * B) * cth * cphi + (zg * W - zb * B) * cth * sphi,
            (zg * W - zb * B) * sth + (xg * W - xb * B) * cth * cphi,
            -(xg * W - xb * B) * cth * sphi - (yg * W - yb * B) * sth,
        ])

    def current_body(self, eta: np.ndarray, v_c: ArrayLike) -> np.ndarray:
        """Current velocity ν_c in body axes (linear part only)."""
        out = np.zeros(6)
        out[:3] = Rzyx(*eta[3:]).T @ np.asarray(v_c, dtype=float)
        return out

    def dynamics(self, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray,
                 v_c: ArrayLike = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
        """State derivative (η̇, ν̇) for the body wrench ``tau`` (N, N m) and current ``v_c``."""
        nu_c = self.current_body(eta, v_c)
        nu_r = nu - nu_c
        rhs = tau - self.C(nu_r) @ nu_r - self.D(nu_r) @ nu_r - self.g_eta(eta)
        nu_dot = np.linalg.solve(self.M, rhs)
        nu_dot[:3] -= np.cross(nu[3:], nu_c[:3])
        return J(eta) @ nu, nu_dot

    def configuration(self, name: str) -> PropulsionConfig:
        """A named configuration of this vehicle (see ``configuration.py``)."""
        try:
            return self.configurations[name]
        except KeyError:
            raise ConfigError(self.source, "configurations", "has no configuration named "
                              f"{name!r} (known: {', '.join(sorted(self.configurations))})"
                              ) from None

    @property
    def baseline_configuration(self) -> PropulsionConfig:
        """The fixed design every optimised configuration is compared against."""
        return self.configuration(self.baseline)


_VEHICLE_FIELDS = {
    "name", "description", "source", "mass", "displaced_volume", "rho", "r_g", "r_b",
    "inertia", "added_mass", "linear_damping", "quadratic_damping", "allocation_weights",
    "thruster_model", "thrusters", "configurations", "baseline", "search", "uncertainty",
    "stress", "bow", "control",
}
_CONTROL_FIELDS = {"integral_limit"}


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate a vehicle YAML file (see ``config/vehicles/``)."""
    from .configuration import load_configuration, load_search_bounds

    path = Path(path)
    f = Fields(load_yaml(path), path)
    f.reject_unknown(_VEHICLE_FIELDS)
    thrusters = load_thrusters(f)
    control = f.sub("control", {})
    control.reject_unknown(_CONTROL_FIELDS)
    uncertainty = load_uncertainty(f.sub("uncertainty", {}))
    vehicle = Vehicle(
        name=f.str("name"),
        # Bounds: physically plausible for anything from a 100 g model to a 100 t vehicle.
        m=f.float("mass", lo=0.1, hi=1e5),
        volume=f.float("displaced_volume", lo=1e-4, hi=1e3),
        r_g=np.array(f.vector("r_g", 3, lo=-50.0, hi=50.0)),
        r_b=np.array(f.vector("r_b", 3, lo=-50.0, hi=50.0)),
        inertia=np.array(f.vector("inertia", 3, lo=1e-6, hi=1e8)),
        added_mass=np.array(f.vector("added_mass", 6, lo=0.0, hi=1e8)),
        d_lin=np.array(f.vector("linear_damping", 6, lo=0.0, hi=1e8)),
        d_quad=np.array(f.vector("quadratic_damping", 6, lo=0.0, hi=1e8)),
        thrusters=thrusters,
        allocation_weights=np.array(f.vector("allocation_weights", 6, default=[1.0] * 6,
                                             lo=0.0, hi=1e3)),
        rho=f.float("rho", RHO_SEAWATER, lo=900.0, hi=1100.0),
        source=str(path),
        uncertainty=uncertainty,
        stress=load_stress(f.sub("stress", {}), uncertainty),
        bow=np.array(f.vector("bow", 3, [0.0, 0.0, 0.0], lo=-50.0, hi=50.0)),
        integral_limit=np.array(control.vector("integral_limit", 6,
                                               list(DEFAULT_INTEGRAL_LIMIT), lo=0.0, hi=10.0)),
    )
    buoyancy_ratio = vehicle.B / vehicle.W
    if not 0.5 <= buoyancy_ratio <= 2.0:
        raise f.error("displaced_volume", f"gives buoyancy {buoyancy_ratio:.2f} x the weight "
                      "(a swimming vehicle is trimmed near 1; check mass and volume)",
                      f.raw("displaced_volume"))
    if np.min(np.linalg.eigvalsh(0.5 * (vehicle.M + vehicle.M.T))) <= 0:
        raise f.error("inertia", "with mass, r_g and added mass gives a mass matrix that is "
                      "not positive definite (CG too far from the origin for this inertia?)",
                      f.raw("inertia"))
    if not np.any(vehicle.allocation_weights > 0):
        raise f.error("allocation_weights", "needs at least one weight > 0",
                      list(vehicle.allocation_weights))
    search = load_search_bounds(f.sub("search"), thrusters)
    raw_configs = f.sub("configurations")
    configs = {str(name): load_configuration(raw_configs.sub(name), thrusters, name=str(name))
               for name in raw_configs.data}
    if not configs:
        raise f.error("configurations", "needs at least one configuration")
    baseline = f.str("baseline", choices=sorted(configs))
    object.__setattr__(vehicle, "configurations", configs)
    object.__setattr__(vehicle, "baseline", baseline)
    object.__setattr__(vehicle, "search", search)
    return vehicle

