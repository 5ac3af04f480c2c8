"""Vectored thrusters: geometry, thrust control matrix, static thrust, lag and power.

Each thruster i sits at r_i (body FRD, m) and points along the unit vector

    d_i(α_i, β_i) = (cos β cos α, cos β sin α, sin β)

with azimuth α about body z (from +x toward +y) and elevation β out of the
body x-y plane (positive toward +z, i.e. down). A thrust T_i (N, negative in
reverse) gives the wrench (T_i d_i, T_i r_i × d_i), so τ = B(α, β) T with the
6×N thrust control matrix B (seed paper eq. 6; Fossen 2011, eq. 11.2).

Static thrust (quadratic propeller law, Yoerger et al. 1990; Fossen 2011,
sec. 9.5): T = K n|n| with K_f forward and K_r reverse, so a thruster gives less thrust astern
(asymmetric propeller). Thrust follows its command with a first-order lag of
time constant ``time_constant``. Orientation servos have a rate limit.

Power (why this model): actuator-disk momentum theory gives the ideal static
power P = |T|^{3/2} / sqrt(2 ρ A) for a disk of area A; a figure of merit per
direction folds in propeller and motor losses. It captures the super-linear cost
of thrust that makes spreading a wrench over several thrusters cheaper than
concentrating it, which is the trade the optimiser weighs against tracking.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .schema import Fields


@dataclass(frozen=True)
class ThrusterSet:
    """N thrusters of one vehicle. Arrays have shape (N,) unless stated; angles in rad."""

    names: tuple[str, ...]
    positions: np.ndarray  # (N, 3) body FRD, m
    az_min: np.ndarray
    az_max: np.ndarray
    el_min: np.ndarray
    el_max: np.ndarray
    max_forward: float  # N
    max_reverse: float  # N (magnitude)
    max_speed: float  # propeller speed at full thrust, rad/s
    time_constant: float  # thrust lag, s
    diameter: float  # propeller diameter, m
    fm_forward: float  # figure of merit ahead
    fm_reverse: float  # figure of merit astern
    max_rate: float  # orientation servo rate limit, rad/s
    servo_time_constant: float  # orientation servo response, s

    @property
    def n(self) -> int:
        """Number of thrusters."""
        return len(self.names)

    @property
    def u_min(self) -> np.ndarray:
        """Lower thrust bound per thruster (reverse), N."""
        return np.full(self.n, -self.max_reverse)

    @property
    def u_max(self) -> np.ndarray:
        """Upper thrust bound per thruster (ahead), N."""
        return np.full(self.n, self.max_forward)

    def power_coefficients(self, rho: float) -> tuple[float, float]:
        """(k_f, k_r) with P = k |T|^1.5, W/N^1.5, for water density ``rho`` (kg/m^3)."""
        area = np.pi * self.diameter**2 / 4.0
        ideal = 1.0 / np.sqrt(2.0 * rho * area)
        return ideal / self.fm_forward, ideal / self.fm_reverse

    def power(self, thrust: ArrayLike, rho: float) -> np.ndarray:
        """Electrical power drawn by thrusts ``thrust`` (N, any shape), W."""
        k_f, k_r = self.power_coefficients(rho)
        thrust = np.asarray(thrust, dtype=float)
        return np.where(thrust >= 0.0, k_f, k_r) * np.abs(thrust) ** 1.5

    def speed(self, thrust: ArrayLike) -> np.ndarray:
        """Propeller speed n (rad/s) giving ``thrust`` under the static model T = K n|n|."""
        thrust = np.asarray(thrust, dtype=float)
        k = np.where(thrust >= 0.0, self.max_forward, self.max_reverse) / self.max_speed**2
        return np.sign(thrust) * np.sqrt(np.abs(thrust) / k)

    def clip_angles(self, azimuth: ArrayLike, elevation: ArrayLike
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Angles clipped into their bounds (for servo targets)."""
        return (np.clip(azimuth, self.az_min, self.az_max),
                np.clip(elevation, self.el_min, self.el_max))


def directions(azimuth: ArrayLike, elevation: ArrayLike) -> np.ndarray:
    """Unit thrust directions, shape (..., N, 3), from angles of shape (..., N)."""
    azimuth = np.asarray(azimuth, dtype=float)
    elevation = np.asarray(elevation, dtype=float)
    ce = np.cos(elevation)
    return np.stack([ce * np.cos(azimuth), ce * np.sin(azimuth), np.sin(elevation)], axis=-1)


def control_matrix(positions: ArrayLike, azimuth: ArrayLike, elevation: ArrayLike
                   ) -> np.ndarray:
    """Thrust control matrix B, shape (..., 6, N): column i is (d_i, r_i × d_i)."""
    d = directions(azimuth, elevation)
    r = np.broadcast_to(np.asarray(positions, dtype=float), d.shape)
    return np.swapaxes(np.concatenate([d, np.cross(r, d)], axis=-1), -1, -2)


_MODEL_FIELDS = {
    "max_forward", "max_reverse", "max_speed", "time_constant", "propeller_diameter",
    "figure_of_merit_forward", "figure_of_merit_reverse", "max_rate_deg",
    "servo_time_constant",
}
_UNIT_FIELDS = {"name", "position", "azimuth_deg", "elevation_deg"}
# Thrusters a vehicle file may list. Vectored AUVs carry 3-8 (the RSM 4, the BlueROV2
# Heavy 8); every candidate of a search carries two angles per thruster and the
# allocation's active set grows with their number, so a file of 1,000 is a mistake to
# name at once, not a vehicle to search over.
MAX_THRUSTERS = 16


def load_thrusters(vehicle_fields: Fields) -> ThrusterSet:
    """Read ``thruster_model`` and ``thrusters`` of a vehicle file (1..MAX_THRUSTERS of them)."""
    model = vehicle_fields.sub("thruster_model")
    model.reject_unknown(_MODEL_FIELDS)
    raw = vehicle_fields.raw("thrusters")
    if isinstance(raw, list) and not 1 <= len(raw) <= MAX_THRUSTERS:
        raise vehicle_fields.error(
            "thrusters", f"must list 1 to {MAX_THRUSTERS} thrusters, got {len(raw)}")
    units = vehicle_fields.items("thrusters")
    names, positions, bounds = [], [], []
    for unit in units:
        unit.reject_unknown(_UNIT_FIELDS)
        names.append(unit.str("name"))
        positions.append(unit.vector("position", 3, lo=-50.0, hi=50.0))
        row = []
        for key in ("azimuth_deg", "elevation_deg"):
            lo, hi = unit.vector(key, 2, lo=-180.0, hi=180.0)
            if lo > hi:
                raise unit.error(key, "min must not exceed max", [lo, hi])
            row += [lo, hi]
        bounds.append(row)
    if len(set(names)) != len(names):
        raise vehicle_fields.error("thrusters", "names must be unique", names)
    b = np.radians(np.array(bounds))
    return ThrusterSet(
        names=tuple(names),
        positions=np.array(positions),
        az_min=b[:, 0], az_max=b[:, 1], el_min=b[:, 2], el_max=b[:, 3],
        max_forward=model.float("max_forward", lo=0.0, lo_open=True, hi=1e6),
        max_reverse=model.float("max_reverse", lo=0.0, lo_open=True, hi=1e6),
        max_speed=model.float("max_speed", lo=0.0, lo_open=True, hi=1e5),
        # The lag is integrated exactly (kernels), so any positive time constant is stable.
        time_constant=model.float("time_constant", lo=1e-4, hi=100.0),
        diameter=model.float("propeller_diameter", lo=0.0, lo_open=True, hi=20.0),
        fm_forward=model.float("figure_of_merit_forward", lo=0.0, hi=1.0, lo_open=True),
        fm_reverse=model.float("figure_of_merit_reverse", lo=0.0, hi=1.0, lo_open=True),
        max_rate=np.radians(model.float("max_rate_deg", lo=0.0, lo_open=True, hi=3600.0)),
        servo_time_constant=model.float("servo_time_constant", lo=1e-4, hi=100.0),
    )
