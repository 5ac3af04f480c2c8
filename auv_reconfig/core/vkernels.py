"""Population-vectorised closed-loop rollout: the lanes of a block side by side in SIMD registers.

``rollout_lanes`` computes what ``kernels.rollout_batch`` computes (same packs,
same ``out`` columns and ``final`` rows, no trace): every lane (candidate ×
ensemble member) flown over the task by its truth plant under computed torque
on the nominal model, bounded allocation, integral action, sensor noise and the
exact thrust lag. The scalar kernel runs one lane per ``prange`` iteration;
here lanes go ``BLOCK`` at a time (``prange`` over blocks), and every stage of
a control step is one loop over the block's lanes that LLVM turns into packed
4-wide (ymm) instructions: measurement and trigonometry, the control law,
allocation, metrics and integral action, the thrust wrenches, the four RK4
stages with the exact lag. ``PROF_*`` name the stages of the optional profile.

Layout. Each block owns one flat float64 scratch array ``S`` of rows of
``BLOCK`` values, lane innermost: lane l's value of row r is ``S[r·BLOCK + l]``.
The rows hold the values shared by all lanes (nominal model, controller
constants, the step's reference: replicated, see below), the lane's parameters
(gains, allocation and truth matrices, truth plant) and its state and stage
outputs. Every access of the step loop is into that one array at an offset that
is a compile-time constant plus the lane, so LLVM proves that the stages'
stores never alias their loads and vectorises without run-time checks. What
was measured to keep a lane loop scalar: loads of one address for all lanes
(from any array: hence the replicated shared rows), a tuple indexed by a loop
variable, numba's zero-division check before every division (hence numpy's
error model), a loop body small enough for LLVM to unroll it before the
vectoriser. The per-call transposition of the NamedTuple packs into this
layout is done once, in numpy (``pack_lanes``); padding lanes (L not a
multiple of ``BLOCK``) copy the last lane and start finished.

The thruster count n is a compile-time constant (the length of the ``nt``
tuple argument), so the loops over thrusters are unrolled inside the lane
loops; numba compiles and caches one kernel per n. The stages are separate
compiled functions called once per step and block (numba's IR inlining copies
a callee per call site: the kernel as one function took minutes to compile).

Allocation is exact: inside the bounds the weighted pseudo-inverse; otherwise
the scalar kernel's primal active set (``kernels.allocate``: the same start,
steps, ratio test, bound choice, multiplier release and iteration cap 6n + 10),
for ``GROUP`` lanes (one register) at once. The free set differs per lane, so
each iteration factors the full n × n matrix in which the rows and columns of
bound variables are replaced by the identity (right-hand side: their value);
the factor of the free block is then the compressed system's with exact zeros
in between. It is an L D Lᵀ factorisation (no square root, one division per
pivot; the scalar kernel uses Cholesky: the two differ by round-off). A group
iterates until none of its lanes changes, lanes that converged (or never left
the bounds, or finished their rollout) frozen, and a block whose lanes are all
inside skips it.

Each lane's thrust lag is its truth member's (rows C_EH, C_EF hold the lane's
e^{−dt/2τ_T}, e^{−dt/τ_T}). Servo slews (``kernels`` module docstring), when a
lane has initial angles, run lane by lane after the step's dynamics with the
scalar kernel's own functions (``kernels.servo_step``, ``kernels.servo_matrices``)
writing the rebuilt matrices into the lane's rows; a lane that has arrived gets
its packed configuration's rows back, and a block with no slewing lane never
enters that stage.

Lanes that finish (diverged or stopped at ``ise_limit``) write their results at
once and are reset to their initial state, so they keep computing finite
numbers that no longer count; a block whose lanes have all finished stops.

Trigonometry: numba's ``math.sin``/``cos`` are library calls that stay scalar
inside a vectorised loop, and llvmlite 0.50 from PyPI is not built with the
SVML patch (with ``intel-cmplr-lib-rt`` installed numba reports the library
loaded but SVML not operational), so ``_sincos`` is a branch-free polynomial
(fdlibm's kernels after a three-part Cody-Waite reduction) within 2⁻⁵² of
libm's results, sharing one reduction between sine and cosine.

Results equal the scalar kernel's to round-off on lanes that never saturate
(measured ~1e-14 relative); on the others tiny differences can grow along
saturated or unstable trajectories (the tests say how close). Results are
bitwise independent of the number of threads and of a lane's neighbours in the
batch: every lane runs the same instructions whatever its block holds.
"""

import math

import numba as nb
import numpy as np
from llvmlite import ir as llvm_ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from . import kernels, math3d
from .kernels import (
    DIVERGENCE_ERROR,
    DIVERGENCE_SPEED,
    OUT_FIELDS,
    OUT_ISE,
    OUT_ISE_BOW,
    OUT_ISE_ORIGIN,
    OUT_MAX_ERROR,
    OUT_MAX_PITCH,
    OUT_MAX_ROLL,
    OUT_SAT,
    STATUS_COMPLETED,
    STATUS_STOPPED,
    STOP_EVERY,
    ControlParams,
    JitOptions,
    LaneParams,
    PlantParams,
    TaskRef,
    Truth,
    euler_rates,
    model_forces,
    no_stop,
    rzyx,
    stop_requested,
)
from .kernels import OUT_DONE as _OUT_DONE
from .kernels import OUT_ENERGY as _OUT_ENERGY
from .kernels import OUT_STATUS as _OUT_STATUS

# Stages inline the scalar kernels' shared pieces and math3d's rotation (see there).
kernels.forget_stale_cache(__file__, (kernels.__file__, math3d.__file__))

# Fast math without 'nnan'/'ninf' (divergence checks must see NaN and inf) and without
# 'reassoc' (it lets LLVM fold the three-part range reduction of _sincos back into one
# product: errors of 1e-15 at |x| ~ 50) or 'afn'; 'arcp' turns repeated divisions into one
# reciprocal. numpy's error model: numba's default puts a zero-division branch before every
# float division, which keeps a loop from vectorising.
JIT: JitOptions = dict(cache=True, nogil=True, error_model="numpy",
                       fastmath={"contract", "arcp", "nsz"})
INLINE: JitOptions = {**JIT, "inline": "always"}

BLOCK = 8  # lanes per block: two ymm registers per row
W = BLOCK
GROUP = 4  # lanes per active-set group: one ymm register


def _rows(start, *sizes):
    """Element offsets (rows × BLOCK) of consecutive row groups from row ``start``; the end."""
    out = []
    at = start
    for size in sizes:
        out.append(at * W)
        at += size
    return (*out, at * W)


# -- the rows of a block's scratch S -------------------------------------------------------
# Lane l's value of row r is S[r * BLOCK + l]; the names below are element offsets (r · BLOCK).
# Values shared by all lanes (nominal model, controller constants, the step's reference) are
# rows too, replicated: LLVM does not vectorise a lane loop that loads loop-invariant
# addresses from an array (measured: scalar code), but does with every load lane-strided.
# The 36 rows from C_IO are laid out like a lane's truth plant from IO (see _forces).
(C_M, C_IO, C_AM, C_DL, C_DQ, C_RG, C_RB, C_MASS, C_WT, C_BU, C_VC, C_ILIM, C_BOW, C_DT, C_EH,
 C_EF, C_KF, C_KR, C_ELL, C_ISEL, C_REF, C_CPD, C_SPD, NSR) = _rows(
    0, 36, 9, 6, 6, 6, 3, 3, 1, 1, 1, 3, 6, 3, 1, 1, 1, 1, 1, 1, 1, 18, 1, 1)
N_SHARED = NSR // W  # C_REF: the step's η_d, η̇_d, η̈_d; C_CPD, C_SPD: cos ψ_d, sin ψ_d
# Per-lane parameters of fixed size (copied from the packed input), then the state.
(KP, KD, KI, RP, X0, W0, SAC, PAD, MEM, VC, MINV, IO, AM, DL, DQ, RG, RB, MASS, WT, BU,
 NPF) = _rows(N_SHARED, 6, 6, 6, 3, 12, 6, 1, 1, 1, 3, 36, 9, 6, 6, 6, 3, 3, 1, 1, 1)
# X state (η, ν), WI integral acceleration, XM measured state, TR / TRM / TRX trigonometry of
# the state, the measurement and an RK4 stage (cos φ, sin φ, cos θ, sin θ, cos ψ, sin ψ),
# TAUD τ_d, ERR e, TAU0 / TAUA wrenches of the thrust now / where the lag tends, XT a stage's
# state, KS k1 + 2 k2 + 2 k3, D a stage's ẋ, then flags and the metrics' accumulators.
(X, WI, XM, TRM, TR, TRX, TAUD, ERR, TAU0, TAUA, XT, KS, D, SAT, ACT, TOL, OUTS, DONE, FIN,
 ISE, ISEO, ISEB, EN, MXR, MXP, MXE, NSAT, E2, NFR) = _rows(
    NPF // W, 12, 6, 12, 6, 6, 6, 6, 6, 6, 6, 12, 12, 12,
    1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1)


@nb.njit(**INLINE)
def _nrows(n):
    """Offsets of the per-lane rows that depend on the thruster count n (constants per n).

    Parameters: UMIN, UMAX, EFF, T0 (n each), PM (n × 6), BW (6 × n: B[j, i] w_j², for
    BᵀW²τ_d), BT (6 × n), H (n × n); state: T (thrust), U (command), G, ST (bound state
    −1/0/1), Y, Z (n each), LM (the factor L, n × n), DINV (1/D, n rows, then D, n rows).
    Returns them and the end of the rows.
    """
    umin = NFR
    umax = umin + n * W
    eff = umax + n * W
    t0 = eff + n * W
    pm = t0 + n * W
    bw = pm + 6 * n * W
    bt = bw + 6 * n * W
    h = bt + 6 * n * W
    t = h + n * n * W
    u = t + n * W
    g = u + n * W
    st = g + n * W
    y = st + n * W
    z = y + n * W
    lm = z + n * W
    dinv = lm + n * n * W  # 1/D (n rows), then D (n rows)
    end = dinv + 2 * n * W
    return umin, umax, eff, t0, pm, bw, bt, h, t, u, g, st, y, z, lm, dinv, end


# -- small pieces ----------------------------------------------------------------------------
TWO_OVER_PI = 0.6366197723675814
PIO2_1 = 1.57079632673412561417e+00  # π/2 in three parts (fdlibm): q · PIO2_1 is exact
PIO2_2 = 6.07710050630396597660e-11
PIO2_2T = 2.02226624879595063154e-21
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
TWO_PI = 2.0 * math.pi


@nb.njit(**INLINE)
def _sincos(x):
    """(sin x, cos x), branch-free: reduction to [−π/4, π/4] and fdlibm's polynomials."""
    q = float(math.floor(x * TWO_OVER_PI + 0.5))
    r = ((x - q * PIO2_1) - q * PIO2_2) - q * PIO2_2T
    z = r * r
    s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    c = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    k = q - 4.0 * float(math.floor(0.25 * q))  # quadrant 0..3
    odd = (k == 1.0) | (k == 3.0)
    sv = c if odd else s
    cv = s if odd else c
    sv = -sv if k >= 2.0 else sv
    cv = -cv if (k == 1.0) | (k == 2.0) else cv
    return sv, cv


@nb.njit(**INLINE)
def _wrap(a):
    """Angle wrapped to [-π, π): ``kernels.wrap`` without the library fmod."""
    y = a + math.pi
    m = y - TWO_PI * float(math.floor(y / TWO_PI))
    m = m - TWO_PI if m >= TWO_PI else m
    m = m + TWO_PI if m < 0.0 else m
    return m - math.pi


@nb.njit(**INLINE)
def _forces(S, o, st, cphi, sphi, cth, sth, u, v, w, p, q, r):  # noqa: N803
    """``kernels.model_forces`` with the model read from S (Io at S[o], then am ... B).

    The order is Io (9), am, dl, dq (6 each), rg, rb (3 each), m, W, B; ``st`` is the
    stride between values (BLOCK: rows of one lane).
    """
    return model_forces(
        cphi, sphi, cth, sth, u, v, w, p, q, r,
        (S[o], S[o + st], S[o + 2 * st], S[o + 3 * st], S[o + 4 * st], S[o + 5 * st],
         S[o + 6 * st], S[o + 7 * st], S[o + 8 * st]),
        (S[o + 9 * st], S[o + 10 * st], S[o + 11 * st], S[o + 12 * st], S[o + 13 * st],
         S[o + 14 * st]),
        (S[o + 15 * st], S[o + 16 * st], S[o + 17 * st], S[o + 18 * st], S[o + 19 * st],
         S[o + 20 * st]),
        (S[o + 21 * st], S[o + 22 * st], S[o + 23 * st], S[o + 24 * st], S[o + 25 * st],
         S[o + 26 * st]),
        (S[o + 27 * st], S[o + 28 * st], S[o + 29 * st]),
        (S[o + 30 * st], S[o + 31 * st], S[o + 32 * st]),
        S[o + 33 * st], S[o + 34 * st], S[o + 35 * st])


# -- stages: each works on lane b of the block, called in ``for b in range(W)`` ---------
@nb.njit(**INLINE)
def _trig(S, b, src, dst):
    """Rows dst.. = (cos φ, sin φ, cos θ, sin θ, cos ψ, sin ψ) of the state rows at src."""
    for k in range(3):
        s, c = _sincos(S[b + src + (3 + k) * W])
        S[b + dst + 2 * k * W] = c
        S[b + dst + (2 * k + 1) * W] = s


@nb.njit(**INLINE)
def _control(S, b):
    """``kernels.computed_torque`` on the measured rows XM/TRM: τ_d -> TAUD, e -> ERR."""
    cphi, sphi = S[b + TRM], S[b + TRM + W]
    cth0, sth = S[b + TRM + 2 * W], S[b + TRM + 3 * W]
    cpsi, spsi = S[b + TRM + 4 * W], S[b + TRM + 5 * W]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rzyx(cphi, sphi, cth0, sth, cpsi, spsi)
    e0, e1, e2 = S[b + XM], S[b + XM + W], S[b + XM + 2 * W]
    n0, n1, n2 = S[b + XM + 6 * W], S[b + XM + 7 * W], S[b + XM + 8 * W]
    w0, w1, w2 = S[b + XM + 9 * W], S[b + XM + 10 * W], S[b + XM + 11 * W]
    rp0, rp1, rp2 = S[b + RP], S[b + RP + W], S[b + RP + 2 * W]
    # ω × r_p and the tracking point's body velocity v + ω × r_p.
    o0 = w1 * rp2 - w2 * rp1
    o1 = w2 * rp0 - w0 * rp2
    o2 = w0 * rp1 - w1 * rp0
    v0, v1, v2 = n0 + o0, n1 + o1, n2 + o2
    phid, thd, psid, cth, tth = euler_rates(cphi, sphi, cth0, sth, w0, w1, w2)
    c = b + C_REF
    pp0 = e0 + r00 * rp0 + r01 * rp1 + r02 * rp2
    pp1 = e1 + r10 * rp0 + r11 * rp1 + r12 * rp2
    pp2 = e2 + r20 * rp0 + r21 * rp1 + r22 * rp2
    vp0 = r00 * v0 + r01 * v1 + r02 * v2
    vp1 = r10 * v0 + r11 * v1 + r12 * v2
    vp2 = r20 * v0 + r21 * v1 + r22 * v2
    er0, er1, er2 = S[c] - pp0, S[c + W] - pp1, S[c + 2 * W] - pp2
    for k in range(3, 6):  # one call site: numba's inlining copies the callee per site
        S[b + ERR + k * W] = _wrap(S[c + k * W] - S[b + XM + k * W])
    er3, er4, er5 = S[b + ERR + 3 * W], S[b + ERR + 4 * W], S[b + ERR + 5 * W]
    # Commanded acceleration of the tracking point: η̈_d + K_d ė + K_p e + w.
    kp, kd, wi = b + KP, b + KD, b + WI
    t0 = S[c + 12 * W] + S[kd] * (S[c + 6 * W] - vp0) + S[kp] * er0 + S[wi]
    t1 = S[c + 13 * W] + S[kd + W] * (S[c + 7 * W] - vp1) + S[kp + W] * er1 + S[wi + W]
    t2 = (S[c + 14 * W] + S[kd + 2 * W] * (S[c + 8 * W] - vp2) + S[kp + 2 * W] * er2
          + S[wi + 2 * W])
    t3 = (S[c + 15 * W] + S[kd + 3 * W] * (S[c + 9 * W] - phid) + S[kp + 3 * W] * er3
          + S[wi + 3 * W])
    t4 = (S[c + 16 * W] + S[kd + 4 * W] * (S[c + 10 * W] - thd) + S[kp + 4 * W] * er4
          + S[wi + 4 * W])
    t5 = (S[c + 17 * W] + S[kd + 5 * W] * (S[c + 11 * W] - psid) + S[kp + 5 * W] * er5
          + S[wi + 5 * W])
    c2 = cth * cth
    td0 = (cphi * tth * w1 - sphi * tth * w2) * phid + (sphi / c2 * w1 + cphi / c2 * w2) * thd
    td1 = (-sphi * w1 - cphi * w2) * phid
    td2 = ((cphi * w1 - sphi * w2) / cth) * phid + ((sphi * w1 + cphi * w2) * tth / cth) * thd
    a0 = t3 - td0
    a1 = t4 - td1
    a2 = t5 - td2
    wd0 = a0 - sth * a2
    wd1 = cphi * a1 + cth * sphi * a2
    wd2 = -sphi * a1 + cth * cphi * a2
    f0 = r00 * t0 + r10 * t1 + r20 * t2
    f1 = r01 * t0 + r11 * t1 + r21 * t2
    f2 = r02 * t0 + r12 * t1 + r22 * t2
    f0 -= (wd1 * rp2 - wd2 * rp1) + (w1 * v2 - w2 * v1)
    f1 -= (wd2 * rp0 - wd0 * rp2) + (w2 * v0 - w0 * v2)
    f2 -= (wd0 * rp1 - wd1 * rp0) + (w0 * v1 - w1 * v0)
    vc0, vc1, vc2 = S[b + C_VC], S[b + C_VC + W], S[b + C_VC + 2 * W]
    c0 = r00 * vc0 + r10 * vc1 + r20 * vc2
    c1 = r01 * vc0 + r11 * vc1 + r21 * vc2
    c2 = r02 * vc0 + r12 * vc1 + r22 * vc2
    f0 += w1 * c2 - w2 * c1
    f1 += w2 * c0 - w0 * c2
    f2 += w0 * c1 - w1 * c0
    g0, g1, g2, g3, g4, g5 = _forces(S, b + C_IO, W, cphi, sphi, cth0, sth, n0 - c0, n1 - c1,
                                     n2 - c2, w0, w1, w2)
    # τ_d = M ν̇* + (C + D) ν + g: ν̇* to rows D (free here), the model forces to TAUD first.
    o = b + D
    S[o], S[o + W], S[o + 2 * W] = f0, f1, f2
    S[o + 3 * W], S[o + 4 * W], S[o + 5 * W] = wd0, wd1, wd2
    o = b + TAUD
    S[o], S[o + W], S[o + 2 * W] = g0, g1, g2
    S[o + 3 * W], S[o + 4 * W], S[o + 5 * W] = g3, g4, g5
    for i in range(6):
        m = b + C_M + 6 * i * W
        acc = 0.0
        for j in range(6):
            acc += S[m + j * W] * S[b + D + j * W]
        S[b + TAUD + i * W] = acc + S[b + TAUD + i * W]
    S[b + ERR] = er0
    S[b + ERR + W] = er1
    S[b + ERR + 2 * W] = er2


@nb.njit(**INLINE)
def _pinv(S, b, n, rows):
    """Pseudo-inverse u = Pm τ_d -> U; OUTS = 1 when it reaches a bound (running lanes).

    At a bound counts as outside, as in ``kernels.allocate`` (a command at its bound is
    saturated): the active set then confirms the bound or releases it.
    """
    umin, umax, _, _, pm, _, _, _, _, ru = rows[:10]
    out = False
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += S[b + pm + (i * 6 + j) * W] * S[b + TAUD + j * W]
        S[b + ru + i * W] = acc
        out = out | (acc <= S[b + umin + i * W]) | (acc >= S[b + umax + i * W])
    o = 1.0 if out & (S[b + DONE] == 0.0) else 0.0
    S[b + OUTS] = o
    return o


@nb.njit(**INLINE)
def _aset_init(S, b, n, rows):
    """Active-set start (``kernels.allocate``): g = BᵀW²τ_d, clamp u to the bounds, tolerance."""
    umin, umax, _, _, _, bw, _, _, _, ru, rg, rst = rows[:12]
    on = S[b + OUTS] != 0.0
    fscale = 1e-12
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += S[b + bw + (j * n + i) * W] * S[b + TAUD + j * W]
        S[b + rg + i * W] = acc
        fscale += abs(acc)
        u = S[b + ru + i * W]
        lo, hi = S[b + umin + i * W], S[b + umax + i * W]
        at_lo = u <= lo
        at_hi = (u >= hi) & (not at_lo)
        uc = lo if at_lo else (hi if at_hi else u)
        sc = -1.0 if at_lo else (1.0 if at_hi else 0.0)
        S[b + ru + i * W] = uc if on else u
        S[b + rst + i * W] = sc if on else 0.0
    S[b + TOL] = 1e-10 * fscale
    S[b + ACT] = 1.0 if on else 0.0


@nb.njit(**INLINE)
def _aset_step(S, b, n, rows):
    """One masked iteration of ``kernels.allocate``'s active set; returns ACT afterwards."""
    umin, umax, _, _, _, _, _, rh, _, ru, rg, rst, ry, rz, rlm, rdi = rows[:16]
    act = S[b + ACT]
    on = act != 0.0
    # Right-hand side of the free block (bound variables: their value) -> Z.
    for i in range(n):
        s = S[b + rg + i * W]
        for j in range(n):
            if S[b + rst + j * W] != 0.0:
                s -= S[b + rh + (i * n + j) * W] * S[b + ru + j * W]
        S[b + rz + i * W] = s if S[b + rst + i * W] == 0.0 else S[b + ru + i * W]
    # H with the bound rows and columns replaced by the identity = L D Lᵀ, L unit lower
    # triangular (rows LM, below the diagonal), 1/D -> DINV: no square root, one division per
    # pivot. Bound variables get D = 1 and zero rows and columns in L, so Z keeps their value.
    for j in range(n):
        fj = S[b + rst + j * W] == 0.0
        for i in range(n):
            if i >= j:
                fi = S[b + rst + i * W] == 0.0
                h = S[b + rh + (i * n + j) * W]
                s = h if fi & fj else (1.0 if i == j else 0.0)
                for k in range(n):
                    if k < j:
                        s -= S[b + rlm + (i * n + k) * W] * S[b + rlm + (j * n + k) * W] * S[
                            b + rdi + (n + k) * W]
                if i == j:
                    d = s if s > 1e-300 else 1e-300
                    S[b + rdi + (n + j) * W] = d
                    S[b + rdi + j * W] = 1.0 / d
                else:
                    S[b + rlm + (i * n + j) * W] = s * S[b + rdi + j * W]
    for i in range(n):
        s = S[b + rz + i * W]
        for k in range(n):
            if k < i:
                s -= S[b + rlm + (i * n + k) * W] * S[b + ry + k * W]
        S[b + ry + i * W] = s
    for ii in range(n):
        i = n - 1 - ii
        s = S[b + ry + i * W] * S[b + rdi + i * W]
        for k in range(n):
            if k > i:
                s -= S[b + rlm + (k * n + i) * W] * S[b + rz + k * W]
        S[b + rz + i * W] = s
    # Ratio test toward the subspace minimiser: the first bound that blocks.
    alpha = 1.0
    blk = -1.0
    for i in range(n):
        u = S[b + ru + i * W]
        z = S[b + rz + i * W]
        step = z - u
        lo = (step < 0.0) & (z < S[b + umin + i * W])
        hi = (step > 0.0) & (z > S[b + umax + i * W])
        t = ((S[b + umin + i * W] if lo else S[b + umax + i * W]) - u) / step
        take = (S[b + rst + i * W] == 0.0) & (lo | hi) & (t < alpha)
        alpha = t if take else alpha
        blk = float(i) if take else blk
    blocked = blk >= 0.0
    for i in range(n):
        u = S[b + ru + i * W]
        free = S[b + rst + i * W] == 0.0
        un = u + alpha * (S[b + rz + i * W] - u) if free else u
        lo, hi = S[b + umin + i * W], S[b + umax + i * W]
        fix = blocked & (blk == float(i))
        lower = un - lo < hi - un
        un = (lo if lower else hi) if fix else un
        sn = (-1.0 if lower else 1.0) if fix else S[b + rst + i * W]
        S[b + ru + i * W] = un if on else u
        S[b + rst + i * W] = sn if on else S[b + rst + i * W]
    # At the subspace minimum: release the bound with the worst multiplier, or stop.
    worst = S[b + TOL]
    rel = -1.0
    for i in range(n):
        gi = -S[b + rg + i * W]
        for j in range(n):
            gi += S[b + rh + (i * n + j) * W] * S[b + ru + j * W]
        st = S[b + rst + i * W]
        viol = -gi if st < 0.0 else gi
        better = (st != 0.0) & (viol > worst)
        worst = viol if better else worst
        rel = float(i) if better else rel
    release = on & (not blocked) & (rel >= 0.0)
    for i in range(n):
        if release & (rel == float(i)):
            S[b + rst + i * W] = 0.0
    act = 0.0 if on & (not blocked) & (rel < 0.0) else act
    S[b + ACT] = act
    return act


@nb.njit(**INLINE)
def _point_error2(S, b, e0, e1, e2, r00, r01, r02, r10, r11, r12, r20, r21, r22, cpsi, spsi,  # noqa: N803
                  rp0, rp1, rp2, x, y, z):
    """``kernels.body_point_error2`` in scalars: body point (x, y, z) against the desired pose."""
    dx, dy, dz = x - rp0, y - rp1, z - rp2
    want0 = S[b + C_REF] + cpsi * dx - spsi * dy
    want1 = S[b + C_REF + W] + spsi * dx + cpsi * dy
    want2 = S[b + C_REF + 2 * W] + dz
    d0 = e0 + r00 * x + r01 * y + r02 * z - want0
    d1 = e1 + r10 * x + r11 * y + r12 * z - want1
    d2 = e2 + r20 * x + r21 * y + r22 * z - want2
    return d0 * d0 + d1 * d1 + d2 * d2


@nb.njit(**INLINE)
def _metrics(S, b, n, rt):
    """The step's ISE terms, maxima, energy and saturation count, on the true state."""
    cphi, sphi = S[b + TR], S[b + TR + W]
    cth, sth = S[b + TR + 2 * W], S[b + TR + 3 * W]
    cpsi, spsi = S[b + TR + 4 * W], S[b + TR + 5 * W]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rzyx(cphi, sphi, cth, sth, cpsi, spsi)
    e0, e1, e2 = S[b + X], S[b + X + W], S[b + X + 2 * W]
    phi, theta, psi = S[b + X + 3 * W], S[b + X + 4 * W], S[b + X + 5 * W]
    rp0, rp1, rp2 = S[b + RP], S[b + RP + W], S[b + RP + 2 * W]
    cpd, spd = S[b + C_CPD], S[b + C_SPD]
    dt = S[b + C_DT]
    # Error of the tracking point, the body origin and the bow (ISE, ISEO, ISEB rows).
    for k in range(3):
        x = rp0 if k == 0 else (0.0 if k == 1 else S[b + C_BOW])
        y = rp1 if k == 0 else (0.0 if k == 1 else S[b + C_BOW + W])
        z = rp2 if k == 0 else (0.0 if k == 1 else S[b + C_BOW + 2 * W])
        e = _point_error2(S, b, e0, e1, e2, r00, r01, r02, r10, r11, r12, r20, r21, r22, cpd,
                          spd, rp0, rp1, rp2, x, y, z)
        if k == 0:
            S[b + E2] = e
        else:
            S[b + ISE + k * W] += e * dt
    e_tp = S[b + E2]
    e_yaw = _wrap(S[b + C_REF + 5 * W] - psi)
    ey = S[b + C_ELL] * e_yaw
    e2t = e_tp + ey * ey
    S[b + E2] = e2t
    S[b + ISE] += e2t * dt
    if e_tp > S[b + MXE]:
        S[b + MXE] = e_tp
    if abs(phi) > S[b + MXR]:
        S[b + MXR] = abs(phi)
    if abs(theta) > S[b + MXP]:
        S[b + MXP] = abs(theta)
    kf, kr = S[b + C_KF], S[b + C_KR]
    p = 0.0
    for j in range(n):
        t = S[b + rt + j * W]
        pos = t >= 0.0
        a = t if pos else -t
        p += (kf if pos else kr) * a * math.sqrt(a)
    S[b + EN] += p * dt
    S[b + NSAT] += S[b + SAT]


@nb.njit(**INLINE)
def _integrate(S, b):
    """Integral action w += K_i e dt unless the allocation saturated; |w| ≤ integral_limit."""
    free = S[b + SAT] == 0.0
    dt = S[b + C_DT]
    for i in range(6):
        w = S[b + WI + i * W]
        v = w + S[b + KI + i * W] * S[b + ERR + i * W] * dt
        lim = S[b + C_ILIM + i * W]
        v = lim if v > lim else (-lim if v < -lim else v)
        S[b + WI + i * W] = v if free else w


@nb.njit(**INLINE)
def _wrenches(S, b, n, rows, first):  # noqa: N803
    """Rows first..first+2 of τ₀ = B_truth T (thrust now) and τ_a = B_truth ε u (its goal)."""
    _, _, eff, _, _, _, bt, _, rt, ru = rows[:10]
    for i in range(first, first + 3):
        s0 = 0.0
        sa = 0.0
        for j in range(n):
            bij = S[b + bt + (i * n + j) * W]
            s0 += bij * S[b + rt + j * W]
            sa += bij * S[b + eff + j * W] * S[b + ru + j * W]
        S[b + TAU0 + i * W] = s0
        S[b + TAUA + i * W] = sa


@nb.njit(**INLINE)
def _derivative(S, b, src, tr, e):  # noqa: N803
    """ẋ = f(x, τ) -> rows D, for the lane's truth plant at the state rows ``src``.

    ``tr``: the rows of the state's trigonometry (``_trig``).

    τ = τ_a + (τ₀ − τ_a) e (exact thrust lag), τ₀ itself for e < 0 (start of the step).
    """
    cphi, sphi = S[b + tr], S[b + tr + W]
    cth, sth = S[b + tr + 2 * W], S[b + tr + 3 * W]
    cpsi, spsi = S[b + tr + 4 * W], S[b + tr + 5 * W]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rzyx(cphi, sphi, cth, sth, cpsi, spsi)
    u, v, w = S[b + src + 6 * W], S[b + src + 7 * W], S[b + src + 8 * W]
    p, q, r = S[b + src + 9 * W], S[b + src + 10 * W], S[b + src + 11 * W]
    vc0, vc1, vc2 = S[b + VC], S[b + VC + W], S[b + VC + 2 * W]
    c0 = r00 * vc0 + r10 * vc1 + r20 * vc2
    c1 = r01 * vc0 + r11 * vc1 + r21 * vc2
    c2 = r02 * vc0 + r12 * vc1 + r22 * vc2
    f0, f1, f2, f3, f4, f5 = _forces(S, b + IO, W, cphi, sphi, cth, sth, u - c0, v - c1, w - c2,
                                     p, q, r)
    t0, ta = b + TAU0, b + TAUA
    first = e < 0.0
    h0 = (S[t0] if first else S[ta] + (S[t0] - S[ta]) * e) - f0
    h1 = (S[t0 + W] if first else S[ta + W] + (S[t0 + W] - S[ta + W]) * e) - f1
    h2 = (S[t0 + 2 * W] if first else S[ta + 2 * W] + (S[t0 + 2 * W] - S[ta + 2 * W]) * e) - f2
    h3 = (S[t0 + 3 * W] if first else S[ta + 3 * W] + (S[t0 + 3 * W] - S[ta + 3 * W]) * e) - f3
    h4 = (S[t0 + 4 * W] if first else S[ta + 4 * W] + (S[t0 + 4 * W] - S[ta + 4 * W]) * e) - f4
    h5 = (S[t0 + 5 * W] if first else S[ta + 5 * W] + (S[t0 + 5 * W] - S[ta + 5 * W]) * e) - f5
    mi = b + MINV
    d6 = (S[mi] * h0 + S[mi + W] * h1 + S[mi + 2 * W] * h2 + S[mi + 3 * W] * h3
          + S[mi + 4 * W] * h4 + S[mi + 5 * W] * h5)
    d7 = (S[mi + 6 * W] * h0 + S[mi + 7 * W] * h1 + S[mi + 8 * W] * h2 + S[mi + 9 * W] * h3
          + S[mi + 10 * W] * h4 + S[mi + 11 * W] * h5)
    d8 = (S[mi + 12 * W] * h0 + S[mi + 13 * W] * h1 + S[mi + 14 * W] * h2
          + S[mi + 15 * W] * h3 + S[mi + 16 * W] * h4 + S[mi + 17 * W] * h5)
    d9 = (S[mi + 18 * W] * h0 + S[mi + 19 * W] * h1 + S[mi + 20 * W] * h2
          + S[mi + 21 * W] * h3 + S[mi + 22 * W] * h4 + S[mi + 23 * W] * h5)
    d10 = (S[mi + 24 * W] * h0 + S[mi + 25 * W] * h1 + S[mi + 26 * W] * h2
           + S[mi + 27 * W] * h3 + S[mi + 28 * W] * h4 + S[mi + 29 * W] * h5)
    d11 = (S[mi + 30 * W] * h0 + S[mi + 31 * W] * h1 + S[mi + 32 * W] * h2
           + S[mi + 33 * W] * h3 + S[mi + 34 * W] * h4 + S[mi + 35 * W] * h5)
    d6 -= q * c2 - r * c1
    d7 -= r * c0 - p * c2
    d8 -= p * c1 - q * c0
    d0 = r00 * u + r01 * v + r02 * w
    d1 = r10 * u + r11 * v + r12 * w
    d2 = r20 * u + r21 * v + r22 * w
    d3, d4, d5, _, _ = euler_rates(cphi, sphi, cth, sth, p, q, r)
    o = b + D
    S[o] = d0
    S[o + W] = d1
    S[o + 2 * W] = d2
    S[o + 3 * W] = d3
    S[o + 4 * W] = d4
    S[o + 5 * W] = d5
    S[o + 6 * W] = d6
    S[o + 7 * W] = d7
    S[o + 8 * W] = d8
    S[o + 9 * W] = d9
    S[o + 10 * W] = d10
    S[o + 11 * W] = d11


@nb.njit(**INLINE)
def _check(S, b):  # noqa: N803
    """FIN = 1 (diverged) or 2 (past the ISE limit) for a running lane after its step."""
    bad = not (S[b + E2] < DIVERGENCE_ERROR * DIVERGENCE_ERROR)
    for i in range(6, 12):
        bad = bad | (not (abs(S[b + X + i * W]) < DIVERGENCE_SPEED))
    trunc = S[b + ISE] > S[b + C_ISEL]
    fin = 1.0 if bad else (2.0 if trunc else 0.0)
    fin = fin if S[b + DONE] == 0.0 else 0.0
    S[b + FIN] = fin
    return 1.0 if fin != 0.0 else 0.0


# -- the stages of one control step, each a loop over the block's lanes ------------------------
# Compiled apart (not inlined into the block loop): numba's IR inlining copies the callee
# per call site, and the kernel as one function took minutes to compile; a call per stage and
# step costs a few ns per lane-step.
@nb.njit(**JIT)
def _sense(S):  # noqa: N803
    """Trigonometry of the true state -> TR; the exact measurement XM, TRM (no noise)."""
    for b in range(W):
        _trig(S, b, X, TR)
    for k in range(12 * W):
        S[XM + k] = S[X + k]
    for k in range(6 * W):
        S[TRM + k] = S[TR + k]


@nb.njit(**JIT)
def _sense_noise(S, noise, s):  # noqa: N803
    """Measurement with the member's sensor noise of step s -> XM, and its trigonometry TRM."""
    for b in range(W):
        m = int(S[b + MEM])
        for i in range(12):
            S[b + XM + i * W] = S[b + X + i * W] + noise[m, s, i]
    for b in range(W):
        _trig(S, b, XM, TRM)


@nb.njit(**JIT)
def _command(S):  # noqa: N803
    """The control law of every lane -> TAUD, ERR."""
    for b in range(W):
        _control(S, b)


@nb.njit(**JIT)
def _allocate(S, nt):  # noqa: N803
    """Allocation of every lane -> U, SAT: pseudo-inverse, then the active set if needed.

    The active set runs in groups of GROUP lanes (one SIMD register), each group on its
    lanes outside the bounds, all at once, until none of them changes. Returns the
    iterations run (summed over groups, in units of whole blocks) and the sum over lanes
    of the iterations in which each was still active.
    """
    n = len(nt)
    rows = _nrows(n)
    rst = rows[11]
    for b in range(W):
        _pinv(S, b, n, rows)
        S[b + SAT] = 0.0
    iterations = 0.0
    busy = 0.0
    for g in range(0, W, GROUP):
        outside = 0
        for b in range(g, g + GROUP):
            outside += S[b + OUTS] != 0.0
        if outside == 0:
            continue
        for b in range(g, g + GROUP):
            _aset_init(S, b, n, rows)
        busy += outside
        active = 0
        for _ in range(6 * n + 10):
            active = 0
            for b in range(g, g + GROUP):
                active += _aset_step(S, b, n, rows) != 0.0
            iterations += GROUP / W
            busy += active
            if active == 0:
                break
        busy -= active
        for b in range(g, g + GROUP):
            sat = False
            for j in range(n):
                sat = sat | (S[b + rst + j * W] != 0.0)
            S[b + SAT] = 1.0 if sat & (S[b + OUTS] != 0.0) else 0.0
    return iterations, busy


@nb.njit(**JIT)
def _account(S, nt, first):  # noqa: N803
    """The step's metrics and integral action.

    On the task's ``first`` step the thrust of a lane that has none yet starts at its first
    command.
    """
    n = len(nt)
    rows = _nrows(n)
    eff, rt, ru = rows[2], rows[8], rows[9]
    for b in range(W):
        if first & (S[b + SAC] != 0.0):
            for j in range(n):
                S[b + rt + j * W] = S[b + eff + j * W] * S[b + ru + j * W]
        _metrics(S, b, n, rt)
        _integrate(S, b)


@nb.njit(**JIT)
def _thrust_wrenches(S, nt):  # noqa: N803
    """The thrust wrenches τ₀ = B T and τ_a = B ε u of every lane (B the truth's)."""
    n = len(nt)
    rows = _nrows(n)
    for b in range(W):  # in two halves: with 8 thrusters all six rows are too big to unroll
        _wrenches(S, b, n, rows, 0)
    for b in range(W):
        _wrenches(S, b, n, rows, 3)


# The RK4 stages do not depend on the thruster count: compiled once for every vehicle.
@nb.njit(**JIT)
def _rk_first(S):  # noqa: N803
    """RK4 stage 1: k1 at x with τ₀ -> KS; XT = x + dt/2 k1."""
    dt = S[C_DT]
    for b in range(W):
        _derivative(S, b, X, TR, -1.0)
        for i in range(12):
            o = b + i * W
            S[o + KS] = S[o + D]
            S[o + XT] = S[o + X] + 0.5 * dt * S[o + D]


@nb.njit(**JIT)
def _rk_mid(S, h):  # noqa: N803
    """RK4 stage 2 or 3: k at XT with τ(dt/2) (the lane's lag); KS += 2k; XT = x + h k."""
    for b in range(W):
        _trig(S, b, XT, TRX)
        _derivative(S, b, XT, TRX, S[b + C_EH])
        for i in range(12):
            o = b + i * W
            S[o + KS] = S[o + KS] + 2.0 * S[o + D]
            S[o + XT] = S[o + X] + h * S[o + D]


@nb.njit(**JIT)
def _rk_last(S):  # noqa: N803
    """RK4 stage 4 and the step: x += dt/6 (k1 + 2 k2 + 2 k3 + k4)."""
    dt = S[C_DT]
    for b in range(W):
        _trig(S, b, XT, TRX)
        _derivative(S, b, XT, TRX, S[b + C_EF])
        for i in range(12):
            o = b + i * W
            S[o + X] = S[o + X] + dt / 6.0 * (S[o + KS] + S[o + D])


@nb.njit(**JIT)
def _lag_and_check(S, nt):  # noqa: N803
    """The thrust after the step's exact lag, then the stop checks; returns the lanes stopped."""
    n = len(nt)
    rows = _nrows(n)
    eff, rt, ru = rows[2], rows[8], rows[9]
    new = 0
    for b in range(W):
        ef = S[b + C_EF]
        for j in range(n):
            a = S[b + eff + j * W] * S[b + ru + j * W]
            S[b + rt + j * W] = a + (S[b + rt + j * W] - a) * ef
        new += _check(S, b) != 0.0
    return new


@nb.njit(**JIT)
def _slew_put(S, b, n, rows, Bt, Ba, Pm, H, wdof):  # noqa: N803
    """Lane b's allocation and truth matrices of this step's angles into their rows (as packed)."""
    pm, bw, bt, h = rows[4], rows[5], rows[6], rows[7]
    for i in range(n):
        for j in range(6):
            S[b + pm + (i * 6 + j) * W] = Pm[i, j]
    for j in range(6):
        for i in range(n):
            S[b + bw + (j * n + i) * W] = Ba[j, i] * wdof[j] * wdof[j]
    for i in range(6):
        for j in range(n):
            S[b + bt + (i * n + j) * W] = Bt[i, j]
    for i in range(n):
        for j in range(n):
            S[b + h + (i * n + j) * W] = H[i, j]


@nb.njit(**JIT)
def _slew(S, nt, lpb, ang, tgt, kef, lim, on, gain, pos, wdof, Bt, Ba, Pm, H, idx, rhs, L, y,  # noqa: N803
          first):
    """Servo slews of the block's slewing lanes (``kernels`` module docstring).

    ``first``: build the matrices of the initial angles. Otherwise advance the angles
    one step (``kernels.servo_step``) and rebuild the matrices (``kernels.servo_matrices``),
    or, for a lane that has arrived, put back its configuration's own rows from
    ``lpb`` (its block's packed parameters). One lane at a time, in scalars: the same
    functions as the scalar kernel, so the same numbers. Returns the lanes still slewing.
    """
    n = len(nt)
    rows = _nrows(n)
    umin, pm, h = rows[0], rows[4], rows[7]
    left = 0
    for b in range(W):
        if not on[b]:
            continue
        if not first and kernels.servo_step(ang[b], tgt[b], gain, lim[b], 2 * n):
            on[b] = False
            for r in range(pm, h + n * n * W, W):
                S[b + r] = lpb[NPF - NSR + r - umin + b]
            continue
        kernels.servo_matrices(ang[b], n, pos, wdof, kef[b], Bt, Ba, Pm, H, idx, rhs, L, y)
        _slew_put(S, b, n, rows, Bt, Ba, Pm, H, wdof)
        left += 1
    return left


@nb.njit(**JIT)
def _emit(S, b, c, n, rt, status, done, out, final):  # noqa: N803
    """Write lane b's results as row c of ``out`` and ``final``."""
    out[c, OUT_ISE] = S[b + ISE]
    out[c, _OUT_ENERGY] = S[b + EN]
    out[c, OUT_SAT] = S[b + NSAT]
    out[c, _OUT_STATUS] = status
    out[c, _OUT_DONE] = done
    out[c, OUT_ISE_ORIGIN] = S[b + ISEO]
    out[c, OUT_ISE_BOW] = S[b + ISEB]
    out[c, OUT_MAX_ROLL] = S[b + MXR]
    out[c, OUT_MAX_PITCH] = S[b + MXP]
    out[c, OUT_MAX_ERROR] = math.sqrt(S[b + MXE])
    for i in range(12):
        final[c, i] = S[b + X + i * W]
    for j in range(n):
        final[c, 12 + j] = S[b + rt + j * W]
    for i in range(6):
        final[c, 12 + n + i] = S[b + WI + i * W]


@intrinsic
def _cycles(typingctx):
    """The CPU's cycle counter (``llvm.readcyclecounter``: RDTSC on x86), for the profile."""
    def codegen(context, builder, signature, args):
        fnty = llvm_ir.FunctionType(llvm_ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen


# Columns of the optional stage profile (cycle-counter ticks summed over a call's blocks).
(PROF_SENSE, PROF_CONTROL, PROF_ALLOCATE, PROF_METRICS, PROF_DYNAMICS, PROF_OUTSIDE,
 PROF_ITERATIONS, PROF_LANE_ITERATIONS) = range(8)
PROF_FIELDS = 8


# -- one block over the whole task -------------------------------------------------------------
@nb.njit(**JIT)
def _block(blk, nt, lp, sh, ref, yaw, noise, out, final, prof, lag, sv, pos, wdof,  # noqa: C901
           tau_s, stop):
    n = len(nt)
    umin, _, _, t0, _, _, _, _, rt, ru, _, rst, _, _, _, _, end = _nrows(n)
    S = np.empty(end)  # noqa: N806
    for k in range(N_SHARED):
        v = sh[k]
        for b in range(W):
            S[k * W + b] = v
    for b in range(W):  # the lane's member's thrust lag
        S[C_EH + b] = lag[blk * W + b, 0]
        S[C_EF + b] = lag[blk * W + b, 1]
    for k in range(NPF - NSR):
        S[NSR + k] = lp[blk, k]
    for k in range(rt - umin):
        S[umin + k] = lp[blk, NPF - NSR + k]
    for b in range(W):
        for i in range(12):
            S[b + X + i * W] = S[b + X0 + i * W]
        for i in range(6):
            S[b + WI + i * W] = S[b + W0 + i * W]
        for j in range(n):
            S[b + rt + j * W] = S[b + t0 + j * W]
            S[b + ru + j * W] = 0.0
            S[b + rst + j * W] = 0.0
        for r in range(SAT, NFR, W):
            S[b + r] = 0.0
        S[b + DONE] = S[b + PAD]
    lanes = out.shape[0]
    steps = ref.shape[0]
    noisy = noise.shape[1] > 0
    timed = prof.shape[0] > 0
    dt = S[C_DT]
    c0 = c1 = 0
    # Servo slews: lanes whose thrusters start at other angles than their configuration's.
    on = np.zeros(W, dtype=np.bool_)
    for b in range(W):
        on[b] = sv[blk * W + b, 5 * n + 1] != 0.0
    slewing = np.any(on)
    m = n if slewing else 0
    ang, tgt = np.empty((W, 2 * m)), np.empty((W, 2 * m))
    kef, lim = np.empty((W, m)), np.empty(W)
    s_bt, s_ba, s_pm = np.empty((6, m)), np.empty((6, m)), np.empty((m, 6))
    s_h, s_l = np.empty((m, m)), np.empty((m, m))
    s_idx, s_rhs, s_y = np.empty(m, dtype=np.int64), np.empty(m), np.empty(m)
    gain = 1.0 - math.exp(-dt / tau_s)
    if slewing:
        for b in range(W):
            c = blk * W + b
            for j in range(2 * n):
                ang[b, j] = sv[c, j]
                tgt[b, j] = sv[c, 2 * n + j]
            for j in range(n):
                kef[b, j] = sv[c, 4 * n + j]
            lim[b] = sv[c, 5 * n]
        _slew(S, nt, lp[blk], ang, tgt, kef, lim, on, gain, pos, wdof, s_bt, s_ba, s_pm, s_h,
              s_idx, s_rhs, s_l, s_y, True)
    status = STATUS_COMPLETED
    done = float(steps)
    for s in range(steps):
        if (s & (STOP_EVERY - 1)) == 0 and stop_requested(stop):
            status = STATUS_STOPPED  # a deadline or a cancel: these lanes do not count
            done = float(s)
            break
        if timed:
            c0 = _cycles()
        for k in range(18):
            v = ref[s, k]
            for b in range(W):
                S[C_REF + k * W + b] = v
        cpd = yaw[s, 0]
        spd = yaw[s, 1]
        for b in range(W):
            S[C_CPD + b] = cpd
            S[C_SPD + b] = spd
        _sense(S)
        if noisy:
            _sense_noise(S, noise, s)
        if timed:
            c1 = _cycles()
            prof[blk, PROF_SENSE] += c1 - c0
        _command(S)
        if timed:
            c0 = _cycles()
            prof[blk, PROF_CONTROL] += c0 - c1
        iterations, busy = _allocate(S, nt)
        if timed:
            c1 = _cycles()
            prof[blk, PROF_ALLOCATE] += c1 - c0
            prof[blk, PROF_ITERATIONS] += iterations
            prof[blk, PROF_LANE_ITERATIONS] += busy
            for b in range(W):
                prof[blk, PROF_OUTSIDE] += S[b + OUTS]
        _account(S, nt, s == 0)
        if timed:
            c0 = _cycles()
            prof[blk, PROF_METRICS] += c0 - c1
        _thrust_wrenches(S, nt)
        _rk_first(S)
        _rk_mid(S, 0.5 * dt)
        _rk_mid(S, dt)
        _rk_last(S)
        new = _lag_and_check(S, nt)
        if slewing:
            slewing = _slew(S, nt, lp[blk], ang, tgt, kef, lim, on, gain, pos, wdof, s_bt, s_ba,
                            s_pm, s_h, s_idx, s_rhs, s_l, s_y, False) > 0
        if timed:
            c1 = _cycles()
            prof[blk, PROF_DYNAMICS] += c1 - c0
        if new > 0:
            finished = 0
            for b in range(W):
                if S[b + FIN] != 0.0:
                    c = blk * W + b
                    if c < lanes:
                        _emit(S, b, c, n, rt, S[b + FIN], s + 1.0, out, final)
                    S[b + DONE] = 1.0
                    S[b + FIN] = 0.0
                    # Keep the finished lane computing finite numbers: back to its start.
                    for i in range(12):
                        S[b + X + i * W] = S[b + X0 + i * W]
                    for i in range(6):
                        S[b + WI + i * W] = 0.0
                    for j in range(n):
                        S[b + rt + j * W] = 0.0
                finished += S[b + DONE] != 0.0
            if finished == W:
                break
    for b in range(W):
        c = blk * W + b
        if S[b + DONE] == 0.0 and c < lanes:
            _emit(S, b, c, n, rt, status, done, out, final)


@nb.njit(parallel=True, **JIT)
def _run(nt, lp, sh, ref, noise, out, final, prof, lag, sv, pos, wdof, tau_s, stop):
    """All blocks of a call, in parallel over blocks."""
    # cos ψ_d, sin ψ_d of every step (libm, as the scalar kernel), once for all blocks.
    yaw = np.empty((ref.shape[0], 2))
    for s in range(ref.shape[0]):
        yaw[s, 0] = math.cos(ref[s, 5])
        yaw[s, 1] = math.sin(ref[s, 5])
    for blk in nb.prange(lp.shape[0]):
        _block(np.int64(blk), nt, lp, sh, ref, yaw, noise, out, final, prof, lag, sv, pos, wdof,
               tau_s, stop)


# -- the call ------------------------------------------------------------------------------------
def param_rows(n: int) -> int:
    """Rows of one lane's packed parameters for n thrusters."""
    umin, t = _nrows.py_func(n)[0], _nrows.py_func(n)[8]
    return (NPF - NSR + t - umin) // W


def pack_lanes(task: TaskRef, nominal: PlantParams, ctrl: ControlParams, truth: Truth,
               lanes: LaneParams, ise_limit: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's inputs: per-lane parameters (blocks, rows × BLOCK), shared scalars, reference.

    Returns (lp, sh, ref, noise, lag, sv) with ``lp`` of shape (blocks, param_rows(n) ·
    BLOCK); ``lag`` (blocks · BLOCK, 2): each lane's e^{−dt/2τ_T}, e^{−dt/τ_T} (its
    member's thrust lag); ``sv`` (blocks · BLOCK, 5n + 2): each lane's initial angles,
    target angles, known efficiencies, servo step bound ω_max dt and whether it slews.
    """
    n = lanes.B_alloc.shape[2]
    count = lanes.B_alloc.shape[0]
    blocks = -(-count // W)
    idx = np.minimum(np.arange(blocks * W), count - 1)
    k = np.asarray(lanes.member, dtype=np.int64)[idx]
    tp = truth.plant
    p = blocks * W
    thrust0 = np.asarray(lanes.thrust0, dtype=float)[idx]
    sac = ~np.all(np.isfinite(thrust0), axis=1)
    pad = np.arange(p) >= count
    w2 = np.asarray(ctrl.wdof, dtype=float)
    bw = np.asarray(lanes.B_alloc, dtype=float)[idx] * w2[:, None] * w2[:, None]
    cols = [lanes.kp[idx], lanes.kd[idx], lanes.ki[idx], lanes.rp[idx], lanes.x0[idx],
            lanes.w0[idx], sac[:, None], pad[:, None], k[:, None], truth.v_c[k],
            tp.Minv[k].reshape(p, 36), tp.Io[k].reshape(p, 9), tp.added_mass[k], tp.d_lin[k],
            tp.d_quad[k], tp.r_g[k], tp.r_b[k], np.asarray(tp.m)[k][:, None],
            np.asarray(tp.W)[k][:, None], np.asarray(tp.B)[k][:, None],
            np.broadcast_to(ctrl.u_min, (p, n)), np.broadcast_to(ctrl.u_max, (p, n)),
            lanes.eff[idx], thrust0, lanes.Pm[idx].reshape(p, 6 * n), bw.reshape(p, 6 * n),
            lanes.B_truth[idx].reshape(p, 6 * n), lanes.H[idx].reshape(p, n * n)]
    flat = np.concatenate([np.asarray(c, dtype=float).reshape(p, -1) for c in cols], axis=1)
    rows = flat.shape[1]
    assert rows == param_rows(n)
    lp = np.ascontiguousarray(flat.reshape(blocks, W, rows).transpose(0, 2, 1)).reshape(
        blocks, rows * W)
    sh = np.zeros(N_SHARED)

    def put(row, values):
        values = np.ravel(np.asarray(values, dtype=float))
        sh[row // W:row // W + values.size] = values

    put(C_M, nominal.M)
    put(C_IO, nominal.Io)
    put(C_AM, nominal.added_mass)
    put(C_DL, nominal.d_lin)
    put(C_DQ, nominal.d_quad)
    put(C_RG, nominal.r_g)
    put(C_RB, nominal.r_b)
    put(C_MASS, [nominal.m, nominal.W, nominal.B])
    put(C_VC, task.v_c)
    put(C_ILIM, ctrl.integral_limit)
    put(C_BOW, ctrl.bow)
    dt = float(task.dt)
    # C_EH, C_EF are per lane (the member's thrust lag, from ``lag``): NaN here.
    put(C_DT, [dt, np.nan, np.nan, ctrl.k_f, ctrl.k_r, ctrl.heading_scale, ise_limit])
    ref = np.ascontiguousarray(np.concatenate([task.ref_p, task.ref_v, task.ref_a], axis=1),
                               dtype=float)
    noise = np.ascontiguousarray(truth.noise, dtype=float)
    per_member = np.array([[math.exp(-0.5 * dt / float(t)), math.exp(-dt / float(t))]
                           for t in np.atleast_1d(truth.tau_t)])
    lag = np.ascontiguousarray(per_member[k])
    a0 = np.asarray(lanes.angles0, dtype=float)[idx]
    target = np.asarray(lanes.angles, dtype=float)[idx]
    slews = np.all(np.isfinite(a0), axis=1) & np.any(a0 != target, axis=1)
    limit = np.asarray(truth.servo_rate, dtype=float)[k] * dt
    sv = np.ascontiguousarray(np.hstack([a0, target, np.asarray(lanes.eff_known)[idx],
                                         limit[:, None], slews[:, None]]), dtype=float)
    return lp, sh, ref, noise, lag, sv


def rollout_lanes(task: TaskRef, nominal: PlantParams, ctrl: ControlParams, truth: Truth,
                  lanes: LaneParams, ise_limit: float, out: np.ndarray, final: np.ndarray,
                  prof: np.ndarray | None = None, stop: np.ndarray | None = None) -> None:
    """Closed-loop rollout of L lanes over one task: ``kernels.rollout_batch`` without a trace.

    Same packs and same results: ``out[c]`` the OUT_* columns, ``final[c]`` the
    last (η, ν, T, w) of lane c (module docstring for how close to the scalar kernel).
    ``prof`` (PROF_FIELDS,), when given, gets the call's stage profile added: cycle-counter
    ticks spent in each stage (summed over blocks and threads), the lane-steps that were
    outside the bounds and the active-set iterations run (summed over blocks).
    ``stop`` (int64 (1,)), when given, is the flag another thread sets to stop the call
    (a deadline or a cancel): the blocks look at it every ``STOP_EVERY`` steps, and the
    lanes it stopped end with status ``STATUS_STOPPED``.
    """
    n = lanes.B_alloc.shape[2]
    count = lanes.B_alloc.shape[0]
    if count == 0:
        return
    lp, sh, ref, noise, lag, sv = pack_lanes(task, nominal, ctrl, truth, lanes,
                                             float(ise_limit))
    o = np.zeros((count, OUT_FIELDS))
    f = np.zeros((count, 12 + n + 6))
    timed = np.zeros((lp.shape[0] if prof is not None else 0, PROF_FIELDS))
    _run((0,) * n, lp, sh, ref, noise, o, f, timed, lag, sv,
         np.ascontiguousarray(ctrl.positions, dtype=float),
         np.ascontiguousarray(ctrl.wdof, dtype=float), float(ctrl.tau_s),
         no_stop() if stop is None else stop)
    if prof is not None:
        prof += timed.sum(axis=0)
    out[:count] = o
    final[:count] = f
