"""Compiled closed-loop kernels, one vehicle at a time: plant, control law, allocation, RK4.

These are the equations of ``vehicle``, ``control`` and ``allocation`` written
out for numba. The single-step functions are what the nodes run (the simulator
steps the *truth* plant with ``rk4_step``; the controller node calls
``computed_torque`` with the *nominal* model; the allocator ``allocate``), and
``rollout_batch`` loops them over a task for many lanes (candidate × ensemble
member), one lane per ``prange`` iteration. ``vkernels`` is the optimiser's
population-vectorised copy of ``rollout_batch``; this scalar loop is its
compiled test oracle (and the numpy model in ``rollout.reference_rollout`` the
oracle of both).

Parameter packs (``PlantParams``, ``LaneParams``, ``TaskRef``; built in
``rollout``) are NamedTuples with named fields, so no index is magic.

Thrust lag, exactly: with the command u held over a step (zero-order hold) a
thruster's thrust T obeys Ṫ = (ε u − T)/τ_T (ε its efficiency), so
T(s) = a + (T₀ − a) e^{−s/τ_T}, a = ε u, at every instant s of the step. The
RK4 stages of the body dynamics evaluate that closed form instead of
integrating T, so the loop is stable for any dt/τ_T (an explicit RK4 on T
diverges beyond dt/τ_T ≈ 2.79).

Servo slews (optional, ``LaneParams.angles0``): a lane may start with its
thrusters at other angles than its configuration's (the previous task's, when a
reconfiguration is applied at a task's start). Each angle then follows its target
as the simulator's rate-limited first-order servo (``plant``),

    α ← α + sat_{±ω_max dt}((α* − α)(1 − e^{−dt/τ_s}))   after every step,

and B(α) of the plant and of the allocator (which follows the measured angles, as
the allocator node does) are rebuilt from the angles of each step
(``servo_matrices``) until every angle is within ``SERVO_SETTLED`` of its target;
then the angles snap to it and the lane flies the configuration's own matrices.
Without initial angles (NaN, the default) nothing of this runs.

Integral action: the control law adds w to the commanded acceleration of the
tracking point, w = Σ K_i e dt (an "integral acceleration", per DOF). It is
frozen on steps whose allocation saturates (conditional integration: no windup
while the thrusters cannot deliver) and clamped to ±``integral_limit``.
"""

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, NamedTuple, TypedDict

import numba as nb
import numpy as np
from numba.core import types
from numba.core.typing.context import BaseContext
from numba.core.typing.templates import Signature
from numba.extending import intrinsic

from . import math3d


class JitOptions(TypedDict, total=False):
    """Keyword arguments of ``numba.njit`` the kernels pass (``JIT``, ``INLINE``).

    A TypedDict rather than a plain dict so that ``nb.njit(**JIT)`` type-checks
    against numba's typed overloads; at run time it is an ordinary dict.
    """

    cache: bool
    nogil: bool
    error_model: Literal["python", "numpy"]
    fastmath: set[str]
    inline: Literal["never", "always"]


# Fast-math without 'nnan'/'ninf': divergence checks must still see NaN and inf.
JIT: JitOptions = dict(cache=True, nogil=True,
                       fastmath={"contract", "arcp", "nsz", "afn", "reassoc"})
# Small kernels are inlined at numba-IR level: a call boundary costs reference-count
# updates on every array argument, which measured 5x the arithmetic of a plant step.
INLINE: JitOptions = {**JIT, "inline": "always"}



def forget_stale_cache(module_file: str, sources: tuple[str, ...],
                       folder: Path | None = None) -> int:
    """Remove a kernels module's numba cache files older than a file it compiles code from.

    numba's cache index checks only the cached function's own file; the kernels
    also inline functions written in ``sources`` (math3d's rotation; kernels' shared
    pieces, for vkernels), so an edit there would otherwise leave a stale kernel in
    the cache. Called at import, before anything is loaded; ``folder`` is numba's
    in-tree cache (``__pycache__`` beside the module) unless given. Returns the
    number of files removed.
    """
    here = Path(module_file)
    folder = folder if folder is not None else here.parent / "__pycache__"
    newest = max(Path(s).stat().st_mtime for s in sources)
    removed = 0
    for f in folder.glob(f"{here.stem}.*.nb[ic]"):
        try:
            if f.stat().st_mtime < newest:
                f.unlink()
                removed += 1
        except FileNotFoundError:  # another process removed it first
            pass
    return removed


forget_stale_cache(__file__, (math3d.__file__,))

# The rotation R(Θ) and the Euler-rate map T(Θ) ω, written once (core/math3d.py) and
# inlined here and in the vectorised kernels.
rzyx = nb.njit(**INLINE)(math3d.rzyx_entries)
euler_rates = nb.njit(**INLINE)(math3d.euler_rates)

DIVERGENCE_SPEED = 20.0  # m/s or rad/s: beyond this a candidate has blown up
DIVERGENCE_ERROR = 100.0  # m

# Columns of rollout_batch's ``out`` (one row per lane).
OUT_ISE, OUT_ENERGY, OUT_SAT, OUT_STATUS, OUT_DONE = 0, 1, 2, 3, 4
OUT_ISE_ORIGIN, OUT_ISE_BOW, OUT_MAX_ROLL, OUT_MAX_PITCH, OUT_MAX_ERROR = 5, 6, 7, 8, 9
OUT_FIELDS = 10
STATUS_COMPLETED, STATUS_DIVERGED, STATUS_TRUNCATED = 0.0, 1.0, 2.0
# Stopped from outside (a deadline or a cancel): the lane's figures cover ``OUT_DONE``
# steps only and do not count.
STATUS_STOPPED = 3.0
# A lane looks at the stop flag every STOP_EVERY control steps (a power of two): a few
# ms of a batch on a loaded machine, one load in tens of thousands of lane-step operations.
STOP_EVERY = 32


@intrinsic
def stop_requested(typingctx: BaseContext,
                   flag: types.Type) -> tuple[Signature, Callable[..., Any]] | None:
    """``flag[0] != 0``, read from memory every time (an atomic load, never hoisted).

    ``flag`` is a one-element int64 array another thread sets while a kernel runs
    (the kernels release the GIL): a plain load could be moved out of the step loop.
    """
    if not (isinstance(flag, types.Array) and flag.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        value = builder.load_atomic(arr.data, "monotonic", 8)
        return builder.icmp_signed("!=", value, value.type(0))
    return types.boolean(flag), codegen


def no_stop() -> np.ndarray:
    """A stop flag that is never set (for a batch that must run to its end)."""
    return np.zeros(1, dtype=np.int64)
# A slewing angle this close to its target (rad) has arrived: it snaps to it.
SERVO_SETTLED = 1e-9
# λ of the allocation's regularisation, times the scale of BᵀW²B (``allocation``).
REGULARISATION = 1e-9


class PlantParams(NamedTuple):
    """Rigid-body and hydrodynamic parameters of one model (truth or nominal).

    Arrays in body FRD about the body origin. For a batch of models every field
    gains a leading axis (K, ...) and the scalars become (K,) arrays.
    """

    M: np.ndarray  # (6, 6) total mass matrix M_RB + M_A, kg and kg m^2
    Minv: np.ndarray  # (6, 6) its inverse
    Io: np.ndarray  # (3, 3) inertia about the body origin, kg m^2
    added_mass: np.ndarray  # (6,) diag(M_A)
    d_lin: np.ndarray  # (6,) linear damping
    d_quad: np.ndarray  # (6,) quadratic damping
    r_g: np.ndarray  # (3,) CG, m
    r_b: np.ndarray  # (3,) CB, m
    m: float  # mass, kg
    W: float  # weight, N
    B: float  # buoyancy, N


class ControlParams(NamedTuple):
    """What the control law and the metrics need besides the nominal model."""

    wdof: np.ndarray  # (6,) allocation weights per DOF
    u_min: np.ndarray  # (N,) thrust command bounds, N
    u_max: np.ndarray  # (N,)
    integral_limit: np.ndarray  # (6,) |w| bound, m/s^2 and rad/s^2
    bow: np.ndarray  # (3,) body point whose error is also reported, m
    tau_t: float  # thrust lag time constant, s
    k_f: float  # power coefficients, W/N^1.5 ahead ...
    k_r: float  # ... and astern
    heading_scale: float  # m/rad: a heading error counts like this much position error
    positions: np.ndarray  # (N, 3) thruster positions, body FRD, m (servo slews rebuild B)
    tau_s: float  # orientation servo time constant, s


class TaskRef(NamedTuple):
    """The task as the loop sees it: reference of the tracking point and the current estimate."""

    ref_p: np.ndarray  # (S, 6) η_d
    ref_v: np.ndarray  # (S, 6) η̇_d
    ref_a: np.ndarray  # (S, 6) η̈_d
    v_c: np.ndarray  # (3,) the controller's estimate of the NED current, m/s
    dt: float  # s


class LaneParams(NamedTuple):
    """Per-lane inputs of ``rollout_batch`` (L lanes = candidates × ensemble members)."""

    member: np.ndarray  # (L,) int: which truth model (row of the batched PlantParams)
    B_alloc: np.ndarray  # (L, 6, N) the allocator's B: angles it believes, known efficiency
    Pm: np.ndarray  # (L, N, 6) its weighted pseudo-inverse
    H: np.ndarray  # (L, N, N) its Hessian BᵀW²B + λI
    B_truth: np.ndarray  # (L, 6, N) the plant's B: true angles
    eff: np.ndarray  # (L, N) true thrust efficiency (fault × thrust-coefficient factor)
    kp: np.ndarray  # (L, 6)
    kd: np.ndarray  # (L, 6)
    ki: np.ndarray  # (L, 6)
    rp: np.ndarray  # (L, 3) tracking point, m
    x0: np.ndarray  # (L, 12) initial (η, ν)
    thrust0: np.ndarray  # (L, N) initial thrust; NaN: start at the first command
    w0: np.ndarray  # (L, 6) initial integral acceleration
    angles0: np.ndarray  # (L, 2N) initial true angles (azimuths, elevations), rad; NaN: none
    angles: np.ndarray  # (L, 2N) the true angles the servos slew to (B_truth's), rad
    eff_known: np.ndarray  # (L, N) efficiencies the allocator knows (B_alloc's column scale)


class Truth(NamedTuple):
    """The truth models of an ensemble: batched plant parameters, currents, sensor noise."""

    plant: PlantParams  # fields with a leading member axis (K, ...)
    v_c: np.ndarray  # (K, 3) true NED current, m/s
    noise: np.ndarray  # (K, S, 12) measurement noise added to (η, ν); (K, 0, 12): none
    tau_t: np.ndarray  # (K,) true thrust lag time constant, s
    servo_rate: np.ndarray  # (K,) true orientation servo rate limit, rad/s


# -- small pieces ----------------------------------------------------------------------------
@nb.njit(**INLINE)
def trig(eta: np.ndarray, tr: np.ndarray) -> None:
    """Fill tr = (cos φ, sin φ, cos θ, sin θ, cos ψ, sin ψ), computed once per state."""
    tr[0] = math.cos(eta[3])
    tr[1] = math.sin(eta[3])
    tr[2] = math.cos(eta[4])
    tr[3] = math.sin(eta[4])
    tr[4] = math.cos(eta[5])
    tr[5] = math.sin(eta[5])


@nb.njit(**INLINE)
def rot(tr: np.ndarray, R: np.ndarray) -> None:  # noqa: N803
    """Fill R with Rzyx(φ, θ, ψ), body FRD to NED, from ``trig`` values."""
    r = rzyx(tr[0], tr[1], tr[2], tr[3], tr[4], tr[5])
    R[0, 0], R[0, 1], R[0, 2] = r[0], r[1], r[2]
    R[1, 0], R[1, 1], R[1, 2] = r[3], r[4], r[5]
    R[2, 0], R[2, 1], R[2, 2] = r[6], r[7], r[8]


Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


@nb.njit(**INLINE)
def model_forces(cphi: float, sphi: float, cth: float, sth: float,  # noqa: N803
                 u: float, v: float, w: float, p: float, q: float, r: float,
                 Io: tuple[float, ...], am: Vec6, dl: Vec6, dq: Vec6,  # noqa: N803
                 rg: Vec3, rb: Vec3, m: float, W: float, Bf: float) -> Vec6:  # noqa: N803
    """C(ν)ν + D(ν)ν + g(η) as a 6-tuple of scalars, the model given as scalars too.

    Rigid body: linear-velocity-independent C_RB (Fossen 2011, eq. 3.60); added
    mass: C_A of a diagonal M_A (eq. 3.46), (−A1 × ω, −A1 × v − A2 × ω);
    damping linear plus quadratic; restoring g(η) (eq. 4.6). ``Io`` the inertia
    about the origin row by row (9), ``am``/``dl``/``dq`` diagonal added mass and
    damping, ``rg``/``rb`` CG and CB, ``m`` mass, ``W``/``Bf`` weight and buoyancy.
    The one place the model's forces are written: ``forces`` (this kernel's arrays)
    and the vectorised kernel's ``_forces`` (its rows) both inline it.
    """
    xg, yg, zg = rg[0], rg[1], rg[2]
    xb, yb, zb = rb[0], rb[1], rb[2]
    wxv0 = q * w - r * v
    wxv1 = r * u - p * w
    wxv2 = p * v - q * u
    rgxw0 = yg * r - zg * q
    rgxw1 = zg * p - xg * r
    rgxw2 = xg * q - yg * p
    iw0 = Io[0] * p + Io[1] * q + Io[2] * r
    iw1 = Io[3] * p + Io[4] * q + Io[5] * r
    iw2 = Io[6] * p + Io[7] * q + Io[8] * r
    a10, a11, a12 = am[0] * u, am[1] * v, am[2] * w
    a20, a21, a22 = am[3] * p, am[4] * q, am[5] * r
    wb = W - Bf
    mx = xg * W - xb * Bf
    my = yg * W - yb * Bf
    mz = zg * W - zb * Bf
    f0 = (m * (wxv0 - (q * rgxw2 - r * rgxw1)) - (a11 * r - a12 * q)
          + (dl[0] + dq[0] * abs(u)) * u + wb * sth)
    f1 = (m * (wxv1 - (r * rgxw0 - p * rgxw2)) - (a12 * p - a10 * r)
          + (dl[1] + dq[1] * abs(v)) * v - wb * cth * sphi)
    f2 = (m * (wxv2 - (p * rgxw1 - q * rgxw0)) - (a10 * q - a11 * p)
          + (dl[2] + dq[2] * abs(w)) * w - wb * cth * cphi)
    f3 = (m * (yg * wxv2 - zg * wxv1) - (iw1 * r - iw2 * q)
          - (a11 * w - a12 * v) - (a21 * r - a22 * q)
          + (dl[3] + dq[3] * abs(p)) * p - my * cth * cphi + mz * cth * sphi)
    f4 = (m * (zg * wxv0 - xg * wxv2) - (iw2 * p - iw0 * r)
          - (a12 * u - a10 * w) - (a22 * p - a20 * r)
          + (dl[4] + dq[4] * abs(q)) * q + mz * sth + mx * cth * cphi)
    f5 = (m * (xg * wxv1 - yg * wxv0) - (iw0 * q - iw1 * p)
          - (a10 * v - a11 * u) - (a20 * q - a21 * p)
          + (dl[5] + dq[5] * abs(r)) * r - mx * cth * sphi - my * sth)
    return f0, f1, f2, f3, f4, f5



@nb.njit(**INLINE)
def forces(cphi: float, sphi: float, cth: float, sth: float,  # noqa: N803
           u: float, v: float, w: float, p: float, q: float, r: float,
           Io: np.ndarray, am: np.ndarray, dl: np.ndarray, dq: np.ndarray,  # noqa: N803
           rg: np.ndarray, rb: np.ndarray, m: float, W: float,  # noqa: N803
           Bf: float) -> Vec6:  # noqa: N803
    """``model_forces`` of a model given as arrays: ``Io`` (3, 3), the others (6,) or (3,)."""
    return model_forces(
        cphi, sphi, cth, sth, u, v, w, p, q, r,
        (Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 0], Io[1, 1], Io[1, 2], Io[2, 0], Io[2, 1],
         Io[2, 2]),
        (am[0], am[1], am[2], am[3], am[4], am[5]), (dl[0], dl[1], dl[2], dl[3], dl[4], dl[5]),
        (dq[0], dq[1], dq[2], dq[3], dq[4], dq[5]), (rg[0], rg[1], rg[2]), (rb[0], rb[1], rb[2]),
        m, W, Bf)


@nb.njit(**INLINE)
def plant_derivative(x: np.ndarray, tau: np.ndarray, v_c: np.ndarray,
                     Minv: np.ndarray, Io: np.ndarray, am: np.ndarray,  # noqa: N803
                     dl: np.ndarray, dq: np.ndarray, rg: np.ndarray, rb: np.ndarray,
                     m: float, W: float, Bf: float, xdot: np.ndarray) -> None:  # noqa: N803
    """Set xdot = f(x, τ) (12,) for x = (η, ν) under the body wrench ``tau`` (6,).

    Relative-velocity form with a constant NED current ``v_c`` (module
    ``vehicle``). Written in scalars so that, inlined, it stays in registers.
    """
    cphi, sphi = math.cos(x[3]), math.sin(x[3])
    cth, sth = math.cos(x[4]), math.sin(x[4])
    cpsi, spsi = math.cos(x[5]), math.sin(x[5])
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rzyx(cphi, sphi, cth, sth, cpsi, spsi)
    u, v, w, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
    # ν_c = Rᵀ v_c (linear part), ν_r = ν − ν_c.
    c0 = r00 * v_c[0] + r10 * v_c[1] + r20 * v_c[2]
    c1 = r01 * v_c[0] + r11 * v_c[1] + r21 * v_c[2]
    c2 = r02 * v_c[0] + r12 * v_c[1] + r22 * v_c[2]
    f0, f1, f2, f3, f4, f5 = forces(cphi, sphi, cth, sth, u - c0, v - c1, w - c2, p, q, r,
                                    Io, am, dl, dq, rg, rb, m, W, Bf)
    h0, h1, h2 = tau[0] - f0, tau[1] - f1, tau[2] - f2
    h3, h4, h5 = tau[3] - f3, tau[4] - f4, tau[5] - f5
    for i in range(6):
        xdot[6 + i] = (Minv[i, 0] * h0 + Minv[i, 1] * h1 + Minv[i, 2] * h2
                       + Minv[i, 3] * h3 + Minv[i, 4] * h4 + Minv[i, 5] * h5)
    # ν̇ = ν̇_r − (ω × ν_c, 0)
    xdot[6] -= q * c2 - r * c1
    xdot[7] -= r * c0 - p * c2
    xdot[8] -= p * c1 - q * c0
    # η̇ = J(η) ν
    xdot[0] = r00 * u + r01 * v + r02 * w
    xdot[1] = r10 * u + r11 * v + r12 * w
    xdot[2] = r20 * u + r21 * v + r22 * w
    xdot[3], xdot[4], xdot[5], _, _ = euler_rates(cphi, sphi, cth, sth, p, q, r)


@nb.njit(**INLINE)
def thrust_wrenches(Bm: np.ndarray, thrust: np.ndarray, u_cmd: np.ndarray,  # noqa: N803
                    eff: np.ndarray, n: int, tau0: np.ndarray, taua: np.ndarray) -> None:
    """τ₀ = B T (thrust now) and τ_a = B ε u (where the lag tends) for one step, (6,) each."""
    for i in range(6):
        s0 = 0.0
        sa = 0.0
        for j in range(n):
            s0 += Bm[i, j] * thrust[j]
            sa += Bm[i, j] * eff[j] * u_cmd[j]
        tau0[i] = s0
        taua[i] = sa


@nb.njit(**INLINE)
def rk4_step(x: np.ndarray, tau0: np.ndarray, taua: np.ndarray, e_half: float,
             e_full: float, v_c: np.ndarray, dt: float,
             Minv: np.ndarray, Io: np.ndarray, am: np.ndarray, dl: np.ndarray,  # noqa: N803
             dq: np.ndarray, rg: np.ndarray, rb: np.ndarray, m: float, W: float,  # noqa: N803
             Bf: float, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray,  # noqa: N803
             k4: np.ndarray, xt: np.ndarray, tau: np.ndarray) -> None:
    """Advance (η, ν) = x[:12] by one RK4 step of ``dt`` s.

    The wrench at stage time s is τ(s) = τ_a + (τ₀ − τ_a) e^{−s/τ_T} (exact
    first-order thrust lag under a held command; ``e_half`` = e^{−dt/2τ_T},
    ``e_full`` = e^{−dt/τ_T}). The thrust itself is advanced by the caller
    (``lag_thrust``).
    """
    for i in range(6):
        tau[i] = tau0[i]
    plant_derivative(x, tau, v_c, Minv, Io, am, dl, dq, rg, rb, m, W, Bf, k1)
    for i in range(6):
        tau[i] = taua[i] + (tau0[i] - taua[i]) * e_half
    for i in range(12):
        xt[i] = x[i] + 0.5 * dt * k1[i]
    plant_derivative(xt, tau, v_c, Minv, Io, am, dl, dq, rg, rb, m, W, Bf, k2)
    for i in range(12):
        xt[i] = x[i] + 0.5 * dt * k2[i]
    plant_derivative(xt, tau, v_c, Minv, Io, am, dl, dq, rg, rb, m, W, Bf, k3)
    for i in range(6):
        tau[i] = taua[i] + (tau0[i] - taua[i]) * e_full
    for i in range(12):
        xt[i] = x[i] + dt * k3[i]
    plant_derivative(xt, tau, v_c, Minv, Io, am, dl, dq, rg, rb, m, W, Bf, k4)
    for i in range(12):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@nb.njit(**INLINE)
def lag_thrust(thrust: np.ndarray, u_cmd: np.ndarray, eff: np.ndarray, e_full: float,
               n: int) -> None:
    """Thrust after one step of the exact first-order lag toward ε u, in place."""
    for j in range(n):
        a = eff[j] * u_cmd[j]
        thrust[j] = a + (thrust[j] - a) * e_full


@nb.njit(**INLINE)
def wrap(a: float) -> float:
    """Angle wrapped to [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@nb.njit(**INLINE)
def computed_torque(eta: np.ndarray, nu: np.ndarray, ref_p: np.ndarray,
                    ref_v: np.ndarray, ref_a: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                    w_int: np.ndarray, rp: np.ndarray, v_c: np.ndarray,
                    M: np.ndarray, Io: np.ndarray, am: np.ndarray, dl: np.ndarray,  # noqa: N803
                    dq: np.ndarray, rg: np.ndarray, rb: np.ndarray, m: float,
                    W: float, Bf: float, tau_d: np.ndarray, err: np.ndarray,  # noqa: N803
                    R: np.ndarray, f6: np.ndarray, t6: np.ndarray, s3: np.ndarray,  # noqa: N803
                    tr: np.ndarray) -> None:
    """Computed-torque law at a body-fixed tracking point (seed paper, Section 3).

    τ_d = M ν̇* + C(ν)ν + D(ν)ν + g(η), where ν̇* makes the tracking point's
    pose η_p = (p + R r_p, Θ) follow η̈_p = η̈_d + K_d ė + K_p e + w exactly
    (``w_int`` the integral acceleration, module docstring):

        ω̇* = T⁻¹ (Θ̈* − Ṫ ω),   v̇* = Rᵀ p̈_p* − ω̇* × r_p − ω × (v + ω × r_p)

    The model terms use the relative velocity ν_r = ν − ν_c for the current
    estimate ``v_c`` (NED), and ν̇_r* = ν̇* + (ω × ν_c, 0), so a known constant
    current is cancelled exactly (module ``vehicle``). ``err`` (6,) receives
    e = η_d − η_p (angles wrapped). Returns nothing.
    """
    trig(eta, tr)
    rot(tr, R)
    w0, w1, w2 = nu[3], nu[4], nu[5]
    # Body velocity of the tracking point v + ω × r_p -> s3[0]; ω × r_p -> s3[1].
    s3[1, 0] = w1 * rp[2] - w2 * rp[1]
    s3[1, 1] = w2 * rp[0] - w0 * rp[2]
    s3[1, 2] = w0 * rp[1] - w1 * rp[0]
    for i in range(3):
        s3[0, i] = nu[i] + s3[1, i]
    phi, theta = eta[3], eta[4]
    cphi, sphi, cth, sth = tr[0], tr[1], tr[2], tr[3]
    # Euler rates Θ̇ = T ω (cos θ guarded, as the Ṫ ω terms below use it).
    phid, thd, psid, cth, tth = euler_rates(cphi, sphi, cth, sth, w0, w1, w2)
    for i in range(3):
        pp = eta[i] + R[i, 0] * rp[0] + R[i, 1] * rp[1] + R[i, 2] * rp[2]
        vp = R[i, 0] * s3[0, 0] + R[i, 1] * s3[0, 1] + R[i, 2] * s3[0, 2]
        err[i] = ref_p[i] - pp
        t6[i] = ref_a[i] + kd[i] * (ref_v[i] - vp) + kp[i] * err[i] + w_int[i]
    err[3] = wrap(ref_p[3] - phi)
    err[4] = wrap(ref_p[4] - theta)
    err[5] = wrap(ref_p[5] - eta[5])
    t6[3] = ref_a[3] + kd[3] * (ref_v[3] - phid) + kp[3] * err[3] + w_int[3]
    t6[4] = ref_a[4] + kd[4] * (ref_v[4] - thd) + kp[4] * err[4] + w_int[4]
    t6[5] = ref_a[5] + kd[5] * (ref_v[5] - psid) + kp[5] * err[5] + w_int[5]
    # Ṫ ω with Ṫ = ∂T/∂φ φ̇ + ∂T/∂θ θ̇.
    c2 = cth * cth
    td0 = (cphi * tth * w1 - sphi * tth * w2) * phid + (sphi / c2 * w1 + cphi / c2 * w2) * thd
    td1 = (-sphi * w1 - cphi * w2) * phid
    td2 = ((cphi * w1 - sphi * w2) / cth) * phid + ((sphi * w1 + cphi * w2) * tth / cth) * thd
    a0 = t6[3] - td0
    a1 = t6[4] - td1
    a2 = t6[5] - td2
    # ω̇* = T⁻¹ (Θ̈* − Ṫ ω), T⁻¹ = [[1, 0, −sθ], [0, cφ, cθ sφ], [0, −sφ, cθ cφ]].
    wd0 = a0 - sth * a2
    wd1 = cphi * a1 + cth * sphi * a2
    wd2 = -sphi * a1 + cth * cphi * a2
    # v̇* = Rᵀ p̈* − ω̇* × r_p − ω × (v + ω × r_p); stored in f6[0:3], ω̇* in f6[3:6].
    for i in range(3):
        f6[i] = R[0, i] * t6[0] + R[1, i] * t6[1] + R[2, i] * t6[2]
    f6[0] -= (wd1 * rp[2] - wd2 * rp[1]) + (w1 * s3[0, 2] - w2 * s3[0, 1])
    f6[1] -= (wd2 * rp[0] - wd0 * rp[2]) + (w2 * s3[0, 0] - w0 * s3[0, 2])
    f6[2] -= (wd0 * rp[1] - wd1 * rp[0]) + (w0 * s3[0, 1] - w1 * s3[0, 0])
    f6[3], f6[4], f6[5] = wd0, wd1, wd2
    # Current in body axes; the plant integrates ν_r, so ask for ν̇_r* = ν̇* + ω × ν_c.
    c0 = R[0, 0] * v_c[0] + R[1, 0] * v_c[1] + R[2, 0] * v_c[2]
    c1 = R[0, 1] * v_c[0] + R[1, 1] * v_c[1] + R[2, 1] * v_c[2]
    c2 = R[0, 2] * v_c[0] + R[1, 2] * v_c[1] + R[2, 2] * v_c[2]
    f6[0] += w1 * c2 - w2 * c1
    f6[1] += w2 * c0 - w0 * c2
    f6[2] += w0 * c1 - w1 * c0
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += M[i, j] * f6[j]
        t6[i] = acc
    f = forces(tr[0], tr[1], tr[2], tr[3], nu[0] - c0, nu[1] - c1, nu[2] - c2, nu[3], nu[4],
               nu[5], Io, am, dl, dq, rg, rb, m, W, Bf)
    for i in range(6):
        tau_d[i] = t6[i] + f[i]


@nb.njit(**INLINE)
def integrate(w_int: np.ndarray, err: np.ndarray, ki: np.ndarray, dt: float,
              saturated: bool, limit: np.ndarray) -> None:
    """Integral acceleration after one step: w += K_i e dt unless saturated; |w| ≤ limit."""
    if saturated:
        return
    for i in range(6):
        v = w_int[i] + ki[i] * err[i] * dt
        if v > limit[i]:
            v = limit[i]
        elif v < -limit[i]:
            v = -limit[i]
        w_int[i] = v


@nb.njit(**INLINE)
def _chol_solve(H, idx, nf, rhs, L, y):  # noqa: N803
    """Solve H[idx, idx] z = rhs (first nf entries) in place of rhs; Cholesky, no allocation."""
    for i in range(nf):
        for j in range(i + 1):
            s = H[idx[i], idx[j]]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    for i in range(nf):
        s = rhs[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(nf - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, nf):
            s -= L[k, i] * rhs[k]
        rhs[i] = s / L[i, i]


@nb.njit(**INLINE)
def allocate(tau_d: np.ndarray, Bm: np.ndarray, Pm: np.ndarray, H: np.ndarray,  # noqa: N803
             wdof: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, n: int, u: np.ndarray,
             g: np.ndarray, state: np.ndarray, idx: np.ndarray, rhs: np.ndarray,
             L: np.ndarray, y: np.ndarray) -> bool:  # noqa: N803
    """Thrusts u minimising ‖W (B u − τ_d)‖² + λ‖u‖² within [u_min, u_max].

    ``Pm`` = (BᵀW²B + λI)⁻¹ BᵀW² and ``H`` = BᵀW²B + λI are precomputed for
    the configuration. Inside the bounds u = Pm τ_d exactly; otherwise a primal
    active-set method (Nocedal & Wright, Alg. 16.3) solves the box-constrained
    problem to optimality in a few iterations (n is small). The tiny λ makes the
    problem strictly convex, so a rank-deficient B gives the minimum-thrust
    solution instead of NaN. Returns True when a bound is active (saturated).
    """
    inside = True
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += Pm[i, j] * tau_d[j]
        u[i] = acc
        # At a bound counts as saturated (the controller node reads saturation off the
        # commands: a command at its bound).
        if acc <= u_min[i] or acc >= u_max[i]:
            inside = False
    if inside:
        return False
    # f = BᵀW²τ_d -> g (reused as the linear term until the loop).
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += Bm[j, i] * wdof[j] * wdof[j] * tau_d[j]
        g[i] = acc
        if u[i] <= u_min[i]:
            u[i] = u_min[i]
            state[i] = -1
        elif u[i] >= u_max[i]:
            u[i] = u_max[i]
            state[i] = 1
        else:
            state[i] = 0
    fscale = 1e-12
    for i in range(n):
        fscale += abs(g[i])
    tol = 1e-10 * fscale
    for _ in range(6 * n + 10):
        nf = 0
        for i in range(n):
            if state[i] == 0:
                idx[nf] = i
                nf += 1
        if nf > 0:
            # Subspace minimiser z_F of the free variables with the rest fixed.
            for a in range(nf):
                i = idx[a]
                s = g[i]
                for j in range(n):
                    if state[j] != 0:
                        s -= H[i, j] * u[j]
                rhs[a] = s
            _chol_solve(H, idx, nf, rhs, L, y)
            alpha = 1.0
            block = -1
            for a in range(nf):
                i = idx[a]
                step = rhs[a] - u[i]
                if step < 0.0 and rhs[a] < u_min[i]:
                    t = (u_min[i] - u[i]) / step
                    if t < alpha:
                        alpha, block = t, i
                elif step > 0.0 and rhs[a] > u_max[i]:
                    t = (u_max[i] - u[i]) / step
                    if t < alpha:
                        alpha, block = t, i
            for a in range(nf):
                i = idx[a]
                u[i] += alpha * (rhs[a] - u[i])
            if block >= 0:
                if u[block] - u_min[block] < u_max[block] - u[block]:
                    u[block], state[block] = u_min[block], -1
                else:
                    u[block], state[block] = u_max[block], 1
                continue
        # At the subspace minimum: release the bound with the worst multiplier.
        worst, release = tol, -1
        for i in range(n):
            if state[i] != 0:
                gi = -g[i]
                for j in range(n):
                    gi += H[i, j] * u[j]
                viol = -gi if state[i] < 0 else gi
                if viol > worst:
                    worst, release = viol, i
        if release < 0:
            break
        state[release] = 0
    sat = False
    for i in range(n):
        if state[i] != 0:
            sat = True
    return sat


@nb.njit(**JIT)
def servo_step(angles: np.ndarray, target: np.ndarray, gain: float, limit: float,
               m: int) -> bool:
    """Advance ``m`` angles one step toward ``target``, in place; True once all have arrived.

    Each moves by (α* − α)·``gain`` (``gain`` = 1 − e^{−dt/τ_s}: the exact first-order
    response over the step) bounded by ±``limit`` (ω_max dt), as ``plant.Plant``'s
    servos do; within ``SERVO_SETTLED`` of its target an angle is there.
    """
    settled = True
    for j in range(m):
        step = (target[j] - angles[j]) * gain
        if step > limit:
            step = limit
        elif step < -limit:
            step = -limit
        angles[j] += step
        if not abs(target[j] - angles[j]) <= SERVO_SETTLED:
            settled = False
    if settled:
        for j in range(m):
            angles[j] = target[j]
    return settled


@nb.njit(**JIT)
def servo_matrices(angles: np.ndarray, n: int, positions: np.ndarray, wdof: np.ndarray,
                   eff_known: np.ndarray, Bt: np.ndarray, Ba: np.ndarray,  # noqa: N803
                   Pm: np.ndarray, H: np.ndarray, idx: np.ndarray, rhs: np.ndarray,  # noqa: N803
                   L: np.ndarray, y: np.ndarray) -> None:  # noqa: N803
    """B(α) of the plant and the allocator's B, Pm, H for thruster ``angles`` (2n,), in place.

    ``thrusters.control_matrix`` and ``allocation.allocation_matrices`` in scalars:
    column j of ``Bt`` is (d_j, r_j × d_j), d_j = (cos β cos α, cos β sin α, sin β);
    ``Ba`` = Bt scaled by the known efficiencies; H = BaᵀW²Ba + λ (tr/n) I and
    Pm = H⁻¹ BaᵀW² (Cholesky). ``idx``, ``rhs``, ``L``, ``y`` are scratch.
    """
    for j in range(n):
        az, el = angles[j], angles[n + j]
        ce = math.cos(el)
        d0, d1, d2 = ce * math.cos(az), ce * math.sin(az), math.sin(el)
        r0, r1, r2 = positions[j, 0], positions[j, 1], positions[j, 2]
        Bt[0, j], Bt[1, j], Bt[2, j] = d0, d1, d2
        Bt[3, j] = r1 * d2 - r2 * d1
        Bt[4, j] = r2 * d0 - r0 * d2
        Bt[5, j] = r0 * d1 - r1 * d0
        for i in range(6):
            Ba[i, j] = Bt[i, j] * eff_known[j]
    trace = 0.0
    for a in range(n):
        for b in range(n):
            s = 0.0
            for i in range(6):
                s += Ba[i, a] * (wdof[i] * wdof[i]) * Ba[i, b]
            H[a, b] = s
        trace += H[a, a]
    reg = REGULARISATION * (trace / n + 1e-12)
    for a in range(n):
        H[a, a] += reg
        idx[a] = a
    for i in range(6):
        w2 = wdof[i] * wdof[i]
        for a in range(n):
            rhs[a] = Ba[i, a] * w2
        _chol_solve(H, idx, n, rhs, L, y)
        for a in range(n):
            Pm[a, i] = rhs[a]


@nb.njit(**JIT)
def efficiency_samples(u: np.ndarray, thrust: np.ndarray, t_prev: np.ndarray, e: float,
                       min_command: float, ratio: np.ndarray, slot: int,
                       estimate: np.ndarray, enough: np.ndarray) -> None:
    """One step of ``faults.FaultDetector``'s efficiency estimate, in place.

    Row ``slot`` of ``ratio`` (window, N) takes each thruster's efficiency sample
    (T − e T₀) / ((1 − e) u) for the command ``u`` held over the step (NaN where
    |u| < ``min_command``: too small to tell); ``enough`` (N,) is set where at
    least half the window holds samples, and there ``estimate`` (N,) becomes
    their median. (The numpy version took 90 µs per step for four thrusters.)
    """
    window, n = ratio.shape
    for i in range(n):
        if abs(u[i]) >= min_command:
            ratio[slot, i] = (thrust[i] - e * t_prev[i]) / ((1.0 - e) * u[i])
        else:
            ratio[slot, i] = np.nan
    col = np.empty(window)
    for i in range(n):
        k = 0
        for r in range(window):
            if math.isfinite(ratio[r, i]):
                col[k] = ratio[r, i]
                k += 1
        enough[i] = k >= (window + 1) // 2
        if enough[i]:
            ordered = np.sort(col[:k])
            estimate[i] = 0.5 * (ordered[(k - 1) // 2] + ordered[k // 2])


@nb.njit(**INLINE)
def _not_following(now: float, prev: float, target: float, gain: float, limit: float,
                   tolerance: float) -> bool:
    """An angle that should have moved toward ``target`` this step and moved < 10 % of it."""
    want = (target - prev) * gain
    if want > limit:
        want = limit
    elif want < -limit:
        want = -limit
    return abs(target - prev) > tolerance and abs(now - prev) < 0.1 * abs(want)


@nb.njit(**JIT)
def stuck_count(azimuth: np.ndarray, elevation: np.ndarray, prev: np.ndarray,
                gain: float, limit: float, tolerance: float, still: np.ndarray) -> None:
    """Count, per thruster, the steps in a row its servo did not follow, in place.

    ``prev`` (4, N): the previous step's azimuths, elevations and their targets;
    the servo there moves by sat_{±limit}((α* − α) ``gain``) (``plant``).
    """
    for i in range(azimuth.shape[0]):
        if (_not_following(azimuth[i], prev[0, i], prev[2, i], gain, limit, tolerance)
                or _not_following(elevation[i], prev[1, i], prev[3, i], gain, limit,
                                  tolerance)):
            still[i] += 1
        else:
            still[i] = 0


@nb.njit(**INLINE)
def power_sum(thrust: np.ndarray, n: int, k_f: float, k_r: float) -> float:
    """Σ P_i, W, with P = k |T|^1.5 (k_f ahead, k_r astern)."""
    p = 0.0
    for j in range(n):
        t = thrust[j]
        if t >= 0.0:
            p += k_f * t * math.sqrt(t)
        else:
            p += k_r * (-t) * math.sqrt(-t)
    return p


@nb.njit(**INLINE)
def body_point_error2(eta: np.ndarray, R: np.ndarray, ref_p: np.ndarray,  # noqa: N803
                      rp: np.ndarray, point: np.ndarray) -> float:
    """Squared position error of body ``point`` against its place in the desired pose.

    The desired pose puts the tracking point ``rp`` on ``ref_p`` with heading ψ_d
    (roll and pitch references are zero): the point belongs at
    ref_p + R_d (point − r_p). Its error is (p + R point) − that.
    """
    cpsi, spsi = math.cos(ref_p[5]), math.sin(ref_p[5])
    dx, dy, dz = point[0] - rp[0], point[1] - rp[1], point[2] - rp[2]
    want0 = ref_p[0] + cpsi * dx - spsi * dy
    want1 = ref_p[1] + spsi * dx + cpsi * dy
    want2 = ref_p[2] + dz
    e0 = eta[0] + R[0, 0] * point[0] + R[0, 1] * point[1] + R[0, 2] * point[2] - want0
    e1 = eta[1] + R[1, 0] * point[0] + R[1, 1] * point[1] + R[1, 2] * point[2] - want1
    e2 = eta[2] + R[2, 0] * point[0] + R[2, 1] * point[1] + R[2, 2] * point[2] - want2
    return e0 * e0 + e1 * e1 + e2 * e2


# -- the whole loop ----------------------------------------------------------------------------
@nb.njit(**JIT)
def _rollout_one(c, task, nominal, ctrl, truth, lanes, ise_limit, out, final, log_index,  # noqa: C901
                 log_x, log_u, log_tau_d, log_tau, log_err, log_sat, stop):
    n = lanes.B_alloc.shape[2]
    x = np.empty(12)
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    xt = np.empty(12)
    xm = np.empty(12)
    thrust = np.empty(n)
    R = np.empty((3, 3))  # noqa: N806
    Rt = np.empty((3, 3))  # noqa: N806
    f6 = np.empty(6)
    t6 = np.empty(6)
    s3 = np.empty((2, 3))
    tr = np.empty(6)
    tau_d = np.empty(6)
    tau = np.empty(6)
    tau0 = np.empty(6)
    taua = np.empty(6)
    err = np.empty(6)
    w_int = np.empty(6)
    u = np.empty(n)
    g = np.empty(n)
    state = np.zeros(n, dtype=np.int64)
    idx = np.empty(n, dtype=np.int64)
    rhs = np.empty(n)
    L = np.empty((n, n))  # noqa: N806
    y = np.empty(n)
    dt = task.dt
    k = lanes.member[c]
    tau_t = truth.tau_t[k]
    e_half = math.exp(-0.5 * dt / tau_t)
    e_full = math.exp(-dt / tau_t)
    ell = ctrl.heading_scale
    # Views hoisted out of the step loop (a view costs reference counting).
    tp = truth.plant
    t_minv, t_io, t_am, t_dl = tp.Minv[k], tp.Io[k], tp.added_mass[k], tp.d_lin[k]
    t_dq, t_rg, t_rb = tp.d_quad[k], tp.r_g[k], tp.r_b[k]
    t_m, t_w, t_b = tp.m[k], tp.W[k], tp.B[k]
    vc_true = truth.v_c[k]
    noisy = truth.noise.shape[1] > 0
    noise = truth.noise[k]
    Ba, Pc, Hc, Bt = lanes.B_alloc[c], lanes.Pm[c], lanes.H[c], lanes.B_truth[c]  # noqa: N806
    eff = lanes.eff[c]
    # Servo slew from the lane's initial angles (none when they are NaN or already there).
    target = lanes.angles[c]
    angles = np.empty(2 * n)
    slewing = False
    given = True
    for j in range(2 * n):
        angles[j] = lanes.angles0[c, j]
        given = given and math.isfinite(angles[j])
        slewing = slewing or angles[j] != target[j]
    slewing = slewing and given
    s_ba = np.empty((6, n))
    s_pm = np.empty((n, 6))
    s_h = np.empty((n, n))
    s_bt = np.empty((6, n))
    servo_gain = 1.0 - math.exp(-dt / ctrl.tau_s)
    servo_limit = truth.servo_rate[k] * dt
    if slewing:
        servo_matrices(angles, n, ctrl.positions, ctrl.wdof, lanes.eff_known[c], s_bt, s_ba,
                       s_pm, s_h, idx, rhs, L, y)
        Ba, Pc, Hc, Bt = s_ba, s_pm, s_h, s_bt  # noqa: N806
    kpc, kdc, kic, rpc = lanes.kp[c], lanes.kd[c], lanes.ki[c], lanes.rp[c]
    origin = np.zeros(3)
    for i in range(12):
        x[i] = lanes.x0[c, i]
    start_at_command = False
    for j in range(n):
        thrust[j] = lanes.thrust0[c, j]
        if not math.isfinite(thrust[j]):
            start_at_command = True
    for i in range(6):
        w_int[i] = lanes.w0[c, i]
    eta = x[0:6]
    etam = xm[0:6]
    num = xm[6:12]
    steps = task.ref_p.shape[0]
    ise = 0.0
    ise_o = 0.0
    ise_b = 0.0
    energy = 0.0
    max_roll = 0.0
    max_pitch = 0.0
    max_err = 0.0
    sat_steps = 0
    diverged = False
    truncated = False
    stopped = False
    done = 0
    logging = c == log_index
    for s in range(steps):
        if (s & (STOP_EVERY - 1)) == 0 and stop_requested(stop):
            stopped = True
            break
        # What the sensors give the controller: the truth, plus noise when modelled.
        for i in range(12):
            xm[i] = x[i] + noise[s, i] if noisy else x[i]
        computed_torque(etam, num, task.ref_p[s], task.ref_v[s], task.ref_a[s], kpc, kdc, w_int,
                        rpc, task.v_c, nominal.M, nominal.Io, nominal.added_mass,
                        nominal.d_lin, nominal.d_quad, nominal.r_g, nominal.r_b, nominal.m,
                        nominal.W, nominal.B, tau_d, err, R, f6, t6, s3, tr)
        sat = allocate(tau_d, Ba, Pc, Hc, ctrl.wdof, ctrl.u_min, ctrl.u_max, n, u, g, state,
                       idx, rhs, L, y)
        if s == 0 and start_at_command:
            # The vehicle was already under control: thrust starts at its first command.
            for j in range(n):
                thrust[j] = eff[j] * u[j]
        # Metrics on the true state (the measured one may be noisy).
        trig(eta, tr)
        rot(tr, Rt)
        ref = task.ref_p[s]
        e_tp = body_point_error2(eta, Rt, ref, rpc, rpc)
        e_yaw = wrap(ref[5] - eta[5])
        e2 = e_tp + (ell * e_yaw) ** 2
        ise += e2 * dt
        ise_o += body_point_error2(eta, Rt, ref, rpc, origin) * dt
        ise_b += body_point_error2(eta, Rt, ref, rpc, ctrl.bow) * dt
        if e_tp > max_err:
            max_err = e_tp
        if abs(eta[3]) > max_roll:
            max_roll = abs(eta[3])
        if abs(eta[4]) > max_pitch:
            max_pitch = abs(eta[4])
        energy += power_sum(thrust, n, ctrl.k_f, ctrl.k_r) * dt
        if sat:
            sat_steps += 1
        if logging:
            for i in range(12):
                log_x[s, i] = x[i]
            for j in range(n):
                log_x[s, 12 + j] = thrust[j]
                log_u[s, j] = u[j]
            for i in range(6):
                log_tau_d[s, i] = tau_d[i]
                acc = 0.0
                for j in range(n):
                    acc += Ba[i, j] * u[j]
                log_tau[s, i] = acc
                log_err[s, i] = err[i]
            log_sat[s] = sat
        integrate(w_int, err, kic, dt, sat, ctrl.integral_limit)
        thrust_wrenches(Bt, thrust, u, eff, n, tau0, taua)
        rk4_step(x, tau0, taua, e_half, e_full, vc_true, dt, t_minv, t_io, t_am, t_dl, t_dq,
                 t_rg, t_rb, t_m, t_w, t_b, k1, k2, k3, k4, xt, tau)
        lag_thrust(thrust, u, eff, e_full, n)
        if slewing:
            if servo_step(angles, target, servo_gain, servo_limit, 2 * n):
                slewing = False
                Ba, Pc, Hc, Bt = (lanes.B_alloc[c], lanes.Pm[c], lanes.H[c],  # noqa: N806
                                  lanes.B_truth[c])
            else:
                servo_matrices(angles, n, ctrl.positions, ctrl.wdof, lanes.eff_known[c], s_bt,
                               s_ba, s_pm, s_h, idx, rhs, L, y)
        done = s + 1
        bad = not (e2 < DIVERGENCE_ERROR * DIVERGENCE_ERROR)
        for i in range(6, 12):
            if not abs(x[i]) < DIVERGENCE_SPEED:
                bad = True
        if bad:
            diverged = True
            break
        if ise > ise_limit:
            # Already hopeless next to the best candidate: stop paying for it.
            truncated = True
            break
    out[c, OUT_ISE] = ise
    out[c, OUT_ENERGY] = energy
    out[c, OUT_SAT] = sat_steps
    out[c, OUT_STATUS] = (STATUS_DIVERGED if diverged else
                          (STATUS_TRUNCATED if truncated else
                           (STATUS_STOPPED if stopped else STATUS_COMPLETED)))
    out[c, OUT_DONE] = done
    out[c, OUT_ISE_ORIGIN] = ise_o
    out[c, OUT_ISE_BOW] = ise_b
    out[c, OUT_MAX_ROLL] = max_roll
    out[c, OUT_MAX_PITCH] = max_pitch
    out[c, OUT_MAX_ERROR] = math.sqrt(max_err)
    for i in range(12):
        final[c, i] = x[i]
    for j in range(n):
        final[c, 12 + j] = thrust[j]
    for i in range(6):
        final[c, 12 + n + i] = w_int[i]


@nb.njit(parallel=True, **JIT)
def rollout_batch(task: TaskRef, nominal: PlantParams, ctrl: ControlParams, truth: Truth,
                  lanes: LaneParams, ise_limit: float, out: np.ndarray, final: np.ndarray,
                  log_index: int, log_x: np.ndarray, log_u: np.ndarray,
                  log_tau_d: np.ndarray, log_tau: np.ndarray, log_err: np.ndarray,
                  log_sat: np.ndarray, stop: np.ndarray) -> None:
    """Closed-loop rollout of L lanes over one task, in parallel over lanes.

    Each lane is a candidate configuration flown on one truth model
    (``lanes.member``); the controller uses the ``nominal`` model and the task's
    current estimate, the plant the lane's truth model, true current and
    efficiencies. ``out[c]`` holds the OUT_* columns (∫e² dt at the tracking
    point, energy J, saturated steps, status, steps done, ∫e² dt at the body
    origin and at the bow, max |roll|, max |pitch| rad, max error m); status
    0 completed, 1 diverged, 2 stopped once ∫e² dt exceeded ``ise_limit``, 3
    stopped because ``stop[0]`` (int64, set by another thread: a deadline or a
    cancel) was seen set; a lane looks at it every ``STOP_EVERY`` steps.
    ``final[c]`` the last (η, ν, T, w). Lane ``log_index`` (−1: none) also
    writes its per-step trace into the ``log_*`` arrays.
    """
    # A parallel loop cannot take tuples of arrays: unpack here, rebuild inside.
    rp0, rv0, ra0, vc0, dt0 = task
    nM, nMinv, nIo, nam, ndl, ndq, nrg, nrb, nm, nW, nB = nominal  # noqa: N806
    cw, cumin, cumax, cil, cbow, ctau, ckf, ckr, chs, cpos, ctaus = ctrl
    tM, tMinv, tIo, tam, tdl, tdq, trg, trb, tm, tW, tB = truth.plant  # noqa: N806
    tvc, tnoise, ttau, tsr = truth.v_c, truth.noise, truth.tau_t, truth.servo_rate
    (lmem, lba, lpm, lh, lbt, leff, lkp, lkd, lki, lrp, lx0, lt0, lw0, la0, lang,
     lek) = lanes
    for c in nb.prange(lba.shape[0]):
        _rollout_one(c, TaskRef(rp0, rv0, ra0, vc0, dt0),
                     PlantParams(nM, nMinv, nIo, nam, ndl, ndq, nrg, nrb, nm, nW, nB),
                     ControlParams(cw, cumin, cumax, cil, cbow, ctau, ckf, ckr, chs, cpos,
                                   ctaus),
                     Truth(PlantParams(tM, tMinv, tIo, tam, tdl, tdq, trg, trb, tm, tW, tB),
                           tvc, tnoise, ttau, tsr),
                     LaneParams(lmem, lba, lpm, lh, lbt, leff, lkp, lkd, lki, lrp, lx0, lt0,
                                lw0, la0, lang, lek),
                     ise_limit, out, final, log_index, log_x, log_u, log_tau_d, log_tau,
                     log_err, log_sat, stop)
