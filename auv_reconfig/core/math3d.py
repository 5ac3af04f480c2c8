"""Kinematic building blocks in Fossen's notation (Fossen 2011, ch. 2 and 3).

Frames: NED world, FRD body. Euler angles Θ = (φ, θ, ψ), zyx convention.
"""

from typing import overload

import numpy as np


def Smtrx(a: np.ndarray) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """Skew-symmetric matrix S(a) such that S(a) b = a × b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


# |cos θ| is held at least this where T(Θ) is evaluated: T is singular at θ = ±90°.
COS_THETA_GUARD = 1e-6


def rzyx_entries(cphi: float, sphi: float, cth: float, sth: float, cpsi: float,
                 spsi: float) -> tuple[float, float, float, float, float, float, float, float,
                                       float]:
    """R_b^n(Θ)'s nine entries row by row from the angles' cosines and sines (eq. 2.18).

    Plain arithmetic, the one place the rotation is written: ``Rzyx`` builds the
    matrix from it, and both numba kernels inline it (``kernels.rzyx``).
    """
    return (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth,
            spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi,
            -sth, cth * sphi, cth * cphi)


def euler_rates(cphi: float, sphi: float, cth: float, sth: float, p: float, q: float,
                r: float) -> tuple[float, float, float, float, float]:
    """Θ̇ = T(Θ) ω (eq. 2.28) for ω = (p, q, r): (φ̇, θ̇, ψ̇, cos θ, tan θ), cos θ guarded.

    The guarded cos θ and its tan θ are returned for the Ṫ ω terms that follow.
    ``Tzyx`` and both numba kernels (``kernels.euler_rates``) use it.
    """
    if abs(cth) < COS_THETA_GUARD:
        cth = COS_THETA_GUARD if cth >= 0 else -COS_THETA_GUARD
    tth = sth / cth
    return p + sphi * tth * q + cphi * tth * r, cphi * q - sphi * r, (sphi * q + cphi * r) / cth, \
        cth, tth


def Rzyx(phi: float, theta: float, psi: float) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """Rotation matrix R_b^n(Θ) from body FRD to NED (Fossen 2011, eq. 2.18)."""
    return np.array(rzyx_entries(np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                                 np.cos(psi), np.sin(psi))).reshape(3, 3)


def Tzyx(phi: float, theta: float) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """Euler-angle rate matrix T(Θ), Θ̇ = T ω (Fossen 2011, eq. 2.28), cos θ guarded.

    Its columns are ``euler_rates`` of the unit rates.
    """
    c, s = (np.cos(phi), np.sin(phi)), (np.cos(theta), np.sin(theta))
    return np.array([euler_rates(*c, *s, *w)[:3] for w in np.eye(3)]).T


def J(eta: np.ndarray) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """6-DOF kinematic transformation J(η) = diag(R(Θ), T(Θ)), η̇ = J(η) ν (eq. 2.40)."""
    out = np.zeros((6, 6))
    out[:3, :3] = Rzyx(eta[3], eta[4], eta[5])
    out[3:, 3:] = Tzyx(eta[3], eta[4])
    return out


def m2c(M: np.ndarray, nu: np.ndarray) -> np.ndarray:  # noqa: N803 - Fossen's symbols
    """Coriolis-centripetal matrix C(ν) of a symmetric 6×6 mass matrix (Fossen 2011, eq. 3.46).

    C is skew-symmetric, so νᵀ C(ν) ν = 0.
    """
    M = 0.5 * (M + M.T)  # noqa: N806
    nu1, nu2 = nu[:3], nu[3:]
    dt_dnu1 = M[:3, :3] @ nu1 + M[:3, 3:] @ nu2
    dt_dnu2 = M[3:, :3] @ nu1 + M[3:, 3:] @ nu2
    C = np.zeros((6, 6))  # noqa: N806
    C[:3, 3:] = -Smtrx(dt_dnu1)
    C[3:, :3] = -Smtrx(dt_dnu1)
    C[3:, 3:] = -Smtrx(dt_dnu2)
    return C


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped to [-π, π)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
