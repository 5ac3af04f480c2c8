"""The ocean current as the vehicle sees it in flight, from the wrench its thrusters give.

Holding station the vehicle's thrusters give what the water takes: with ν̇ ≈ 0,

    τ = B(α) T = F(ν − ν_c(c)) + g(η),   F(ν_r) = C(ν_r) ν_r + D(ν_r) ν_r,

T the measured thrusts, α the measured angles, ν_c(c) the current c in the body
frame (Fossen 2011, §8.3), F and g the nominal model's. ``CurrentEstimator``
averages τ and the state over the last ``window`` s of a task where the
reference is at rest (a transit's final hold, a station keeping) and solves
that relation for the horizontal current (north, east) by Gauss-Newton on
surge, sway and yaw; the offset is what it finds minus the task's planned
current. It reads the thrusters' wrench, not the controller's integral: on a
vehicle with four thrusters for six DOF the integral also holds what the
allocation cannot give in roll and pitch (measured here: 6 cm/s of apparent
current on the nominal plant), the achieved wrench does not. The model's other
errors (damping, added mass) still bias it, so it is an estimate: clipped to
``limit`` m/s, taken as zero below ``deadband``, and a refinement that uses
it is only flown when it beats the plan on the same plants (``core.policy``).
"""

import numpy as np
from numpy.typing import ArrayLike

from .thrusters import control_matrix
from .vehicle import Vehicle

DOFS = [0, 1, 5]  # surge, sway and yaw carry the horizontal current's drag
# m/s: offsets below this are not taken (what a settled hold of the shipped mission gives
# on the nominal plant, measured: well below it).
DEADBAND = 0.02
EVERY = 5  # steps between samples (the wrench is a few microseconds of numpy per sample)


def current_error(vehicle: Vehicle, eta: ArrayLike, nu: ArrayLike, tau: ArrayLike,
                  planned: ArrayLike, iterations: int = 8) -> np.ndarray:
    """δc (3,) m/s NED, horizontal: the current ``tau`` (6,) says minus ``planned`` (3,).

    ``eta``, ``nu`` (6,) the (mean) state at rest, ``tau`` the (mean) thrust wrench,
    body frame. Returns zeros when the relation is singular (no drag sees the
    current).
    """
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    need = (np.asarray(tau, dtype=float) - vehicle.g_eta(eta))[DOFS]
    planned = np.asarray(planned, dtype=float)

    def drag(c):
        nu_r = nu - vehicle.current_body(eta, c)
        return (vehicle.C(nu_r) @ nu_r + vehicle.D(nu_r) @ nu_r)[DOFS]

    dc = np.zeros(2)
    h = 1e-4
    for _ in range(iterations):
        c = planned + np.r_[dc, 0.0]
        jac = np.empty((len(DOFS), 2))
        for j in range(2):
            step = np.zeros(3)
            step[j] = h
            jac[:, j] = (drag(c + step) - drag(c - step)) / (2 * h)
        if np.linalg.matrix_rank(jac, tol=1e-9) < 2:
            return np.zeros(3)
        delta, *_ = np.linalg.lstsq(jac, need - drag(c), rcond=None)
        dc = dc + delta
        if np.max(np.abs(delta)) < 1e-7:
            break
    return np.r_[dc, 0.0]


class CurrentEstimator:
    """Running estimate of the planned currents' error (module docstring).

    ``add`` one control step of a task in flight; ``end_task`` closes the task's
    window and updates ``offset`` (3,) m/s NED; ``estimate(planned)`` is planned +
    offset.
    """

    def __init__(self, vehicle: Vehicle, window: float = 10.0, limit: float = 0.3,
                 deadband: float = DEADBAND, min_rest: float = 0.5):
        self.vehicle = vehicle
        self.window = float(window)
        self.limit = float(limit)
        self.deadband = float(deadband)
        self.min_rest = float(min_rest)  # share of the window the rest must fill
        self.offset = np.zeros(3)
        self.samples = 0  # samples behind the offset (0: never estimated)
        # (t, eta, nu, tau) of the current task, at rest
        self._rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self._planned = np.zeros(3)
        self._k = 0

    def start_task(self, planned: ArrayLike) -> None:
        """A task begins; ``planned`` (3,) is its planned current."""
        self._rows = []
        self._planned = np.asarray(planned, dtype=float)
        self._k = 0

    def add(self, t: float, eta: ArrayLike, nu: ArrayLike, thrust: ArrayLike, azimuth: ArrayLike,
            elevation: ArrayLike, moving: bool = False) -> None:
        """Account one step: measured state, thrusts (N,) N and angles (N,) rad.

        Only steps where the reference is at rest (``moving`` false) count, one in
        ``EVERY``: there the thrusters hold a steady drag, not a manoeuvre.
        """
        self._k += 1
        if moving or self._k % EVERY:
            return
        B = control_matrix(self.vehicle.thrusters.positions, azimuth, elevation)  # noqa: N806
        tau = B @ np.asarray(thrust, dtype=float)
        self._rows.append((float(t), np.asarray(eta, dtype=float),
                           np.asarray(nu, dtype=float), tau))
        while self._rows and self._rows[-1][0] - self._rows[0][0] > self.window:
            self._rows.pop(0)

    def end_task(self) -> np.ndarray:
        """Update ``offset`` from the task's last ``window`` s at rest; returns it.

        A task with less rest than ``min_rest`` of the window keeps the offset.
        """
        rows, self._rows = self._rows, []
        if len(rows) < 2 or rows[-1][0] - rows[0][0] < self.min_rest * self.window:
            return self.offset
        eta = np.mean([r[1] for r in rows], axis=0)
        nu = np.mean([r[2] for r in rows], axis=0)
        tau = np.mean([r[3] for r in rows], axis=0)
        dc = current_error(self.vehicle, eta, nu, tau, self._planned)
        norm = float(np.linalg.norm(dc))
        if norm > self.limit:
            dc = dc * (self.limit / norm)
        elif norm < self.deadband:
            dc = np.zeros(3)
        self.offset = dc
        self.samples = len(rows)
        return self.offset

    def estimate(self, planned: ArrayLike) -> np.ndarray:
        """The current to expect where ``planned`` (3,) m/s NED is the plan's."""
        return np.asarray(planned, dtype=float) + self.offset
