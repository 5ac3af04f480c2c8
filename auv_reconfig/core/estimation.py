"""The ocean current as the vehicle sees it in flight, from the controller's integral action.

The controller runs computed torque on the nominal model with an estimate ĉ of
the current (the task's planned current) and integral action w on the
tracking error (``core.control``). Where the vehicle tracks steadily the
integral has grown to command what the model misses: with the current truly
c = ĉ + δc, the extra body wrench it asks for is

    τ_w = M a_w ≈ F(ν − ν_c(ĉ + δc)) − F(ν − ν_c(ĉ)),   F(ν_r) = C(ν_r) ν_r + D(ν_r) ν_r,

a_w the body acceleration of w (its linear part rotated into the body, its
angular part through T(Θ)⁻¹), ν_c(c) the current in the body frame (Fossen
2011, §8.3). ``CurrentEstimator`` averages w and the state over the last
``window`` s of a task and solves that relation for the horizontal δc (north,
east) by Gauss-Newton on surge, sway and yaw. The integral also takes up
every other model error (damping, added mass, buoyancy), so δc is an
estimate, not a measurement: it is clipped to ``limit`` m/s, and the
refinement that uses it is only flown when it beats the plan on the same
plants (``core.policy``); below ``DEADBAND`` it is taken as zero.
"""

import numpy as np

from .math3d import Rzyx, Tzyx

DOFS = (0, 1, 5)  # surge, sway and yaw carry the horizontal current's drag
# m/s: offsets below this are not taken: on the nominal plant (no current error) the
# estimate of the shipped mission's tasks came out at 1-2 cm/s, what the integral holds
# of transients and the model's other terms.
DEADBAND = 0.03


def _hydro(vehicle, eta, nu, current):
    nu_r = nu - vehicle.current_body(eta, current)
    return vehicle.C(nu_r) @ nu_r + vehicle.D(nu_r) @ nu_r


def current_offset(vehicle, eta, nu, w, current, iterations=6):
    """δc (3,) m/s NED, horizontal: what the integral ``w`` (6,) says the current misses.

    ``eta``, ``nu`` (6,) the (mean) state, ``current`` (3,) the estimate the
    controller used. Returns zeros when the relation is singular (no drag sees
    the current, e.g. at rest with linear damping zero).
    """
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    w = np.asarray(w, dtype=float)
    R = Rzyx(*eta[3:])  # noqa: N806
    a_w = np.r_[R.T @ w[:3], np.linalg.solve(Tzyx(eta[3], eta[4]), w[3:])]
    target = (vehicle.M @ a_w)[list(DOFS)]
    base = _hydro(vehicle, eta, nu, current)[list(DOFS)]
    dc = np.zeros(2)
    h = 1e-4
    for _ in range(iterations):
        c = np.asarray(current, dtype=float) + np.r_[dc, 0.0]
        f = _hydro(vehicle, eta, nu, c)[list(DOFS)] - base
        jac = np.empty((len(DOFS), 2))
        for j in range(2):
            step = np.zeros(3)
            step[j] = h
            jac[:, j] = (_hydro(vehicle, eta, nu, c + step)[list(DOFS)]
                         - _hydro(vehicle, eta, nu, c - step)[list(DOFS)]) / (2 * h)
        if np.linalg.matrix_rank(jac, tol=1e-9) < 2:
            return np.zeros(3)
        delta, *_ = np.linalg.lstsq(jac, target - f, rcond=None)
        dc = dc + delta
        if np.max(np.abs(delta)) < 1e-6:
            break
    return np.r_[dc, 0.0]


class CurrentEstimator:
    """Running estimate of the current's error from the integral action (module docstring).

    ``add`` one control step of a task in flight; ``end_task`` closes the task's
    window and updates ``offset`` (3,) m/s NED, the error of the planned
    currents the vehicle saw; ``estimate(planned)`` is planned + offset.
    """

    def __init__(self, vehicle, window=10.0, limit=0.3, deadband=DEADBAND):
        self.vehicle = vehicle
        self.window = float(window)
        self.limit = float(limit)
        self.deadband = float(deadband)
        self.offset = np.zeros(3)
        self.samples = 0  # steps behind the offset (0: never estimated)
        self._rows = []  # (t, eta, nu, w) of the current task
        self._current = np.zeros(3)
        self._planned = np.zeros(3)

    def start_task(self, current, planned=None):
        """A task begins, flown with the controller's estimate ``current`` (plan: ``planned``)."""
        self._rows = []
        self._current = np.asarray(current, dtype=float)
        self._planned = self._current if planned is None else np.asarray(planned, dtype=float)

    def add(self, t, eta, nu, w):
        """Account one step (``w`` the controller's integral acceleration, or None)."""
        if w is None:
            return
        self._rows.append((float(t), np.asarray(eta, dtype=float), np.asarray(nu, dtype=float),
                           np.asarray(w, dtype=float)))
        while self._rows and self._rows[-1][0] - self._rows[0][0] > self.window:
            self._rows.pop(0)

    def end_task(self):
        """Update ``offset`` from the task's last ``window`` s; returns it."""
        if len(self._rows) < 2:
            return self.offset
        eta = np.mean([r[1] for r in self._rows], axis=0)
        nu = np.mean([r[2] for r in self._rows], axis=0)
        w = np.mean([r[3] for r in self._rows], axis=0)
        dc = current_offset(self.vehicle, eta, nu, w, self._current)
        norm = float(np.linalg.norm(dc))
        if norm > self.limit:
            dc = dc * (self.limit / norm)
        elif norm < self.deadband:
            dc = np.zeros(3)  # within what the integral shows on the nominal plant
        # The offset is of the planned currents: what this task's estimate already held
        # beyond its plan stays in.
        self.offset = (self._current - self._planned) + dc
        self.samples = len(self._rows)
        self._rows = []
        return self.offset

    def estimate(self, planned):
        """The current to expect where ``planned`` (3,) m/s NED is the plan's."""
        return np.asarray(planned, dtype=float) + self.offset
