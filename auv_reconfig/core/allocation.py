"""Thrust allocation: thrusts from a desired body wrench under thrust bounds.

    minimise ‖W (B u − τ_d)‖² + λ ‖u‖²   subject to  u_min ≤ u ≤ u_max

W weights the six DOF (a vehicle with four thrusters reaches at most four; the
weights say which matter, e.g. leave roll and pitch to the restoring moment).
λ is tiny (``REGULARISATION`` times the scale of BᵀW²B): it makes the problem
strictly convex, so an under-actuated B gives the least-thrust solution and no
NaN. Within the bounds the answer is the weighted pseudo-inverse; at the bounds
an active-set method finds the true constrained minimum rather than clipping
(which would bend the wrench). The compiled solver is ``kernels.allocate``; the
allocator node and the optimiser's rollout both call it.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .kernels import REGULARISATION  # one constant for this and the kernels
from .thrusters import ThrusterSet


def allocation_matrices(B: ArrayLike, weights: ArrayLike) -> tuple[np.ndarray, np.ndarray]:  # noqa: N803
    """(Pm, H) for one or a batch of B (…, 6, N): Pm = H⁻¹ BᵀW², H = BᵀW²B + λI."""
    B = np.asarray(B, dtype=float)  # noqa: N806
    w2 = np.asarray(weights, dtype=float) ** 2
    btw2 = np.swapaxes(B, -1, -2) * w2
    H = btw2 @ B  # noqa: N806
    n = B.shape[-1]
    scale = np.trace(H, axis1=-2, axis2=-1)[..., None, None] / n + 1e-12
    H = H + REGULARISATION * scale * np.eye(n)  # noqa: N806
    Pm = np.linalg.solve(H, btw2)  # noqa: N806
    return Pm, H


@dataclass
class AllocationResult:
    """One allocation: thrusts (N), the wrench B u they give (N, N m) and saturation."""

    thrust: np.ndarray
    achieved: np.ndarray
    saturated: bool


class Allocator:
    """Allocation for one thruster configuration; rebuild when the angles change.

    ``efficiency`` (N,) is what the allocator knows of each thruster's health:
    its column of B is scaled by it, so a thruster declared dead (0) is given
    no thrust and a degraded one is asked for what it can still deliver.
    """

    def __init__(self, thrusters: ThrusterSet, weights: ArrayLike, azimuth: ArrayLike,
                 elevation: ArrayLike, efficiency: ArrayLike | None = None):
        self.thrusters = thrusters
        self.weights = np.ascontiguousarray(weights, dtype=float)
        if self.weights.shape != (6,) or not np.isfinite(self.weights).all():
            raise ValueError(f"weights: need 6 finite DOF weights, got "
                             f"{np.ravel(self.weights).tolist()}")
        self.u_min = np.ascontiguousarray(thrusters.u_min)
        self.u_max = np.ascontiguousarray(thrusters.u_max)
        n = thrusters.n
        self.efficiency = np.ones(n) if efficiency is None else self._checked(efficiency)
        self._scratch = (np.empty(n), np.empty(n), np.zeros(n, dtype=np.int64),
                         np.empty(n, dtype=np.int64), np.empty(n), np.empty((n, n)),
                         np.empty(n))
        self._positions = np.ascontiguousarray(thrusters.positions, dtype=float)
        self._bt = np.empty((6, n))  # B unscaled by the efficiencies (scratch)
        self.set_angles(azimuth, elevation)

    def set_angles(self, azimuth: ArrayLike, elevation: ArrayLike) -> None:
        """Rebuild B(α, β) and its allocation matrices for new thruster angles (rad).

        The rollout's own ``kernels.servo_matrices`` (a few µs; the numpy
        ``control_matrix`` and ``allocation_matrices`` it equals took 100 µs, and the
        allocator node rebuilds at every step the measured angles move).
        """
        n = self.thrusters.n
        self.azimuth = np.array(azimuth, dtype=float).reshape(-1)
        self.elevation = np.array(elevation, dtype=float).reshape(-1)
        if self.azimuth.shape != (n,) or self.elevation.shape != (n,):
            raise ValueError(f"angles: need {n} azimuths and {n} elevations (rad), got "
                             f"{self.azimuth.tolist()} and {self.elevation.tolist()}")
        _u, _g, _state, idx, rhs, L, y = self._scratch  # noqa: N806
        self.B, self.Pm, self.H = np.empty((6, n)), np.empty((n, 6)), np.empty((n, n))
        kernels.servo_matrices(np.concatenate([self.azimuth, self.elevation]), n,
                               self._positions, self.weights, self.efficiency, self._bt,
                               self.B, self.Pm, self.H, idx, rhs, L, y)

    def _checked(self, efficiency: ArrayLike) -> np.ndarray:
        eff = np.array(efficiency, dtype=float).reshape(-1)
        if eff.shape != (self.thrusters.n,) or not np.all((eff >= 0) & (eff <= 1)):
            raise ValueError(f"efficiency: needs {self.thrusters.n} values in [0, 1], got "
                             f"{eff.tolist()}")
        return eff

    def set_efficiency(self, efficiency: ArrayLike) -> None:
        """Rebuild for new known thruster efficiencies (N,), 0..1."""
        self.efficiency = self._checked(efficiency)
        self.set_angles(self.azimuth, self.elevation)

    def solve(self, tau_d: ArrayLike) -> AllocationResult:
        """Allocate the desired wrench ``tau_d`` (6,)."""
        tau_d = np.ascontiguousarray(tau_d, dtype=float)
        if tau_d.shape != (6,) or not np.isfinite(tau_d).all():
            raise ValueError(f"tau_d: must be 6 finite numbers, got {tau_d.tolist()}")
        u, g, state, idx, rhs, L, y = self._scratch  # noqa: N806
        sat = kernels.allocate(tau_d, self.B, self.Pm, self.H, self.weights, self.u_min,
                               self.u_max, self.thrusters.n, u, g, state, idx, rhs, L, y)
        return AllocationResult(thrust=u.copy(), achieved=self.B @ u, saturated=bool(sat))
