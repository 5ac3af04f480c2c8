"""Computed-torque control at a body-fixed tracking point (seed paper, Section 3).

    τ_d = M (ν̇*) + C(ν)ν + D(ν)ν + g(η)

where ν̇* is the body acceleration that gives the tracking point's pose
η_p = (p + R r_p, Θ) the acceleration η̈_d + K_d ė + K_p e + w, e = η_d − η_p,
w = Σ K_i e dt the integral action (it takes up what the model misses: a wrong
current estimate, a mismatched damping or buoyancy)
(per-DOF gains; feedback linearisation in the NED frame, Fossen 2011,
sec. 12.3). With an exact model and unbounded thrust the
error obeys ë + K_d ė + K_p e = 0 in every DOF: natural frequency √K_p and
damping ratio K_d / (2√K_p).

The controller is given an estimate of the constant ocean current (the task's
current: an AUV estimates it from DVL and model), so the model terms use the
relative velocity; a wrong estimate is left to the feedback.

This is the numpy reference; ``kernels.computed_torque`` is the compiled copy
the rollout and the controller node run.
"""

import numpy as np
from numpy.typing import ArrayLike

from .math3d import Rzyx, Smtrx, Tzyx, wrap_angle
from .vehicle import Vehicle


def tracking_point_pose(eta: np.ndarray, nu: np.ndarray, r_p: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Pose η_p (6,) and its rate η̇_p (6,) of the body point ``r_p``."""
    R = Rzyx(*eta[3:])  # noqa: N806
    pose = np.r_[eta[:3] + R @ r_p, eta[3:]]
    rate = np.r_[R @ (nu[:3] + np.cross(nu[3:], r_p)), Tzyx(eta[3], eta[4]) @ nu[3:]]
    return pose, rate


def computed_torque(vehicle: Vehicle, eta: np.ndarray, nu: np.ndarray, eta_d: np.ndarray,
                    eta_d_dot: np.ndarray, eta_d_ddot: np.ndarray, kp: np.ndarray,
                    kd: np.ndarray, r_p: np.ndarray, v_c: ArrayLike = (0.0, 0.0, 0.0),
                    w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Desired body wrench τ_d (6,) and the error e (6,, yaw wrapped).

    ``v_c`` is the controller's estimate of the constant NED current: the model
    terms are taken at ν_r = ν − ν_c and the acceleration asked of ν_r is
    ν̇* + (ω × ν_c, 0), so a correctly estimated current is cancelled. ``w``
    (6,) is the integral acceleration Σ K_i e dt added to the commanded one
    (integral action; its update and anti-windup are the loop's, see ``kernels``).
    """
    pose, rate = tracking_point_pose(eta, nu, r_p)
    e = eta_d - pose
    e[3:] = wrap_angle(e[3:])
    a_star = eta_d_ddot + kd * (eta_d_dot - rate) + kp * e
    if w is not None:
        a_star = a_star + w
    phi, theta = eta[3], eta[4]
    T = Tzyx(phi, theta)  # noqa: N806
    theta_dot = T @ nu[3:]
    h = 1e-7
    # Ṫ by central differences of T along (φ̇, θ̇): an independent check of the
    # closed form in the kernel.
    T_dot = ((Tzyx(phi + h * theta_dot[0], theta + h * theta_dot[1])  # noqa: N806
              - Tzyx(phi - h * theta_dot[0], theta - h * theta_dot[1])) / (2 * h))
    w_dot = np.linalg.solve(T, a_star[3:] - T_dot @ nu[3:])
    R = Rzyx(*eta[3:])  # noqa: N806
    w = nu[3:]
    v_dot = R.T @ a_star[:3] - np.cross(w_dot, r_p) - Smtrx(w) @ (nu[:3] + np.cross(w, r_p))
    nu_c = vehicle.current_body(eta, v_c)
    nu_r = nu - nu_c
    nu_r_dot = np.r_[v_dot + np.cross(w, nu_c[:3]), w_dot]
    tau = (vehicle.M @ nu_r_dot + vehicle.C(nu_r) @ nu_r + vehicle.D(nu_r) @ nu_r
           + vehicle.g_eta(eta))
    return tau, e
