"""A vehicle's parameters laid out for the compiled kernels (``kernels.PlantParams`` & co.).

One place turns a ``Vehicle`` into the NamedTuples the kernels take: the plant
parameters (truth or nominal), the controller's extras and batches of plants
for an ensemble. Units as in ``vehicle``.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np

from .kernels import ControlParams, PlantParams

HEADING_SCALE = 1.0  # m/rad: a heading error of 1 rad counts like 1 m of position error

# ``vehicle`` below is a vehicle.Vehicle, annotated Any: importing Vehicle here would close
# an import circle (vehicle -> uncertainty -> packs).


def plant_params(vehicle: Any) -> PlantParams:
    """The kernels' PlantParams of ``vehicle`` (its model as written in the file)."""
    M = vehicle.M  # noqa: N806
    return PlantParams(
        M=np.ascontiguousarray(M), Minv=np.ascontiguousarray(np.linalg.inv(M)),
        Io=np.ascontiguousarray(vehicle.I_o),
        added_mass=np.ascontiguousarray(vehicle.added_mass, dtype=float),
        d_lin=np.ascontiguousarray(vehicle.d_lin, dtype=float),
        d_quad=np.ascontiguousarray(vehicle.d_quad, dtype=float),
        r_g=np.ascontiguousarray(vehicle.r_g, dtype=float),
        r_b=np.ascontiguousarray(vehicle.r_b, dtype=float),
        m=float(vehicle.m), W=float(vehicle.W), B=float(vehicle.B))


def stack_plants(plants: Sequence[PlantParams]) -> PlantParams:
    """One batched PlantParams (leading member axis) from a list of PlantParams."""
    # Every field of the batch is an array, m, W and B too, not the scalars PlantParams names.
    return PlantParams(*(  # type: ignore[arg-type]
        np.ascontiguousarray(np.stack([getattr(p, f) for p in plants]))
        for f in PlantParams._fields))


def control_params(vehicle: Any) -> ControlParams:
    """The kernels' ControlParams of ``vehicle``: allocation weights, bounds, lag, power, servo."""
    t = vehicle.thrusters
    k_f, k_r = t.power_coefficients(vehicle.rho)
    return ControlParams(
        wdof=np.ascontiguousarray(vehicle.allocation_weights, dtype=float),
        u_min=np.ascontiguousarray(t.u_min, dtype=float),
        u_max=np.ascontiguousarray(t.u_max, dtype=float),
        integral_limit=np.ascontiguousarray(vehicle.integral_limit, dtype=float),
        bow=np.ascontiguousarray(vehicle.bow, dtype=float),
        tau_t=float(t.time_constant), k_f=float(k_f), k_r=float(k_r),
        heading_scale=HEADING_SCALE,
        positions=np.ascontiguousarray(t.positions, dtype=float),
        tau_s=float(t.servo_time_constant))


# What a search's rollout depends on, hashed for the result cache: the positions are hashed
# as the thrusters' below, and the servo time constant only acts in slews, which no search
# flies (so the keys of earlier caches and plans stay valid).
_HASHED_CONTROL = ("wdof", "u_min", "u_max", "integral_limit", "bow", "tau_t", "k_f", "k_r",
                   "heading_scale")


def problem_arrays(vehicle: Any) -> list[np.ndarray]:
    """Every number of ``vehicle`` a rollout depends on, for hashing (result cache keys)."""
    p, c = plant_params(vehicle), control_params(vehicle)
    arrays = [np.asarray(getattr(p, f), dtype=float).ravel() for f in PlantParams._fields]
    arrays += [np.asarray(getattr(c, f), dtype=float).ravel() for f in _HASHED_CONTROL]
    arrays += [vehicle.thrusters.positions.ravel(), vehicle.search.lower, vehicle.search.upper]
    return arrays
