"""Kinematic building blocks in Fossen's notation (Fossen 2011, ch. 2 and 3).

Frames: NED world, FRD body. Euler angles Θ = (φ, θ, ψ), zyx convention.
"""

from typing import overload

import numpy as np


def Smtrx(a: np.ndarray) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """Skew-symmetric matrix S(a) such that S(a) b = a × b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def Rzyx(phi: float, theta: float, psi: float) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """Rotation matrix R_b^n(Θ) from body FRD to NED (Fossen 2011, eq. 2.18)."""
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    return np.array([
        [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
        [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
        [-sth, cth * sphi, cth * cphi],
    ])


def Tzyx(phi: float, theta: float) -> np.ndarray:  # noqa: N802 - Fossen's symbol
    """Euler-angle rate matrix T(Θ), Θ̇ = T ω (Fossen 2011, eq. 2.28); singular at θ = ±90°."""
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, tth = np.cos(theta), np.tan(theta)
    return np.array([
        [1.0, sphi * tth, cphi * tth],
        [0.0, cphi, -sphi],
        [0.0, sphi / cth, cphi / cth],
    ])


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
