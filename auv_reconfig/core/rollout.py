"""Closed-loop rollout of a task: truth plant + computed torque on the nominal model + allocation.

One control step: the controller computes τ_d from the measured state at t_k
(the truth, plus sensor noise when the ensemble models it), the reference and
its integral acceleration, with the *nominal* model and the task's planned
current; allocation turns τ_d into thrust commands for the thruster angles and
efficiencies it *knows*; the *truth* plant (its own parameters, the true
current, the true angles and efficiencies) is integrated over dt by RK4 with
the exact first-order thrust lag (``kernels``).

A rollout runs many *lanes* at once: every candidate configuration on every
member of an ensemble of truth plants (``uncertainty.Ensemble``; by default the
one nominal member), lane = candidate × K + member. ``Rollout.run`` runs them in
one compiled call, the population-vectorised kernel (``vkernels``) when it is
available and asked for, else the scalar one (``kernels.rollout_batch``);
``simulate`` runs one configuration and keeps its trace; ``reference_rollout``
is the same loop in plain numpy (slow: the oracle of the tests and the
benchmark's Python baseline).

Metrics per lane (what the optimiser scores):

* ``ise``: ∫ (‖p_d − p_p‖² + (ℓ e_ψ)²) dt, m² s, with ℓ = ``HEADING_SCALE`` m/rad,
  at the tracking point, on the true state; ``rms`` = √(ise / T), m;
* ``rms_origin``, ``rms_bow``: the same position error at the body origin and at
  the vehicle's bow point, each against its place in the desired pose;
* ``energy``: ∫ Σ P_i dt, J, thruster power model of ``thrusters``;
* ``saturation``: fraction of steps with an active thrust bound;
* ``max_roll``, ``max_pitch`` (rad), ``max_error`` (m).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, TypeAlias, cast, overload

import numba
import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .allocation import allocation_matrices
from .configuration import PropulsionConfig, genome_size
from .faults import ThrusterHealth
from .kernels import LaneParams, TaskRef, Truth
from .math3d import Rzyx, Tzyx, wrap_angle
from .packs import HEADING_SCALE, control_params, plant_params
from .tasks import Task
from .thrusters import control_matrix
from .uncertainty import Ensemble, Perturbation
from .vehicle import Vehicle

__all__ = ["HEADING_SCALE", "BatchResult", "Rollout", "Trace", "genome_matrix",
           "initial_state", "reference_rollout", "simulate"]


# Candidates of a rollout: one configuration, a sequence of them, or genome rows (P, 2N + 21).
_Candidates: TypeAlias = PropulsionConfig | Sequence[PropulsionConfig] | np.ndarray


def genome_matrix(configs: _Candidates, n: int) -> np.ndarray:
    """Stack configurations (or genome rows) into a (P, 2N + 21) array."""
    if isinstance(configs, PropulsionConfig):
        configs = [configs]
    if isinstance(configs, np.ndarray):
        x = np.atleast_2d(np.asarray(configs, dtype=float))
    else:
        x = np.array([c.to_vector() for c in configs], dtype=float)
    if x.shape[1] != genome_size(n):
        raise ValueError(f"genome: expected {genome_size(n)} values per candidate for {n} "
                         f"thrusters, got {x.shape[1]}")
    return x


def initial_state(task: Task, r_p: ArrayLike) -> np.ndarray:
    """State (η, ν) that puts the tracking point ``r_p`` on the task reference where it starts.

    That is t = ``task.start_time`` (0 for a whole task). ``r_p`` may be (3,) or
    (P, 3); the result is (12,) or (P, 12).
    """
    pos, vel, _ = task.reference(np.array([task.start_time]))
    r_p = np.asarray(r_p, dtype=float)
    single = r_p.ndim == 1
    r_p = np.atleast_2d(r_p)
    eta0 = pos[0]
    R = Rzyx(*eta0[3:])  # noqa: N806
    w = np.linalg.solve(Tzyx(eta0[3], eta0[4]), vel[0, 3:])
    out = np.empty((r_p.shape[0], 12))
    out[:, :6] = eta0
    out[:, :3] -= r_p @ R.T
    out[:, 6:9] = R.T @ vel[0, :3] - np.cross(w, r_p)
    out[:, 9:] = w
    return out[0] if single else out


@dataclass
class BatchResult:
    """Metrics of L lanes on one task (arrays of shape (L,), lane = candidate × K + member)."""

    ise: np.ndarray
    rms: np.ndarray
    energy: np.ndarray
    saturation: np.ndarray
    diverged: np.ndarray
    truncated: np.ndarray  # stopped early at the ISE limit (hopeless candidates)
    steps_done: np.ndarray
    final: np.ndarray  # (L, 12 + N + 6) last state (η, ν, T, w)
    duration: float  # s
    rms_origin: np.ndarray | None = None
    rms_bow: np.ndarray | None = None
    max_roll: np.ndarray | None = None  # rad
    max_pitch: np.ndarray | None = None  # rad
    max_error: np.ndarray | None = None  # m
    members: int = 1
    stopped: np.ndarray | None = None  # stopped from outside (deadline, cancel): do not count

    def grid(self, values: ArrayLike) -> np.ndarray:
        """``values`` (L,) as (P, K): one row per candidate, one column per ensemble member."""
        return np.asarray(values).reshape(-1, self.members)


@dataclass
class Trace:
    """Per-step record of one rollout (S steps), for reports and tests."""

    t: np.ndarray  # (S,) s
    eta: np.ndarray  # (S, 6)
    nu: np.ndarray  # (S, 6)
    thrust: np.ndarray  # (S, N) actual thrust, N
    command: np.ndarray  # (S, N) commanded thrust, N
    tau_d: np.ndarray  # (S, 6) desired wrench
    tau: np.ndarray  # (S, 6) wrench of the commanded thrusts (allocator's B)
    error: np.ndarray  # (S, 6) η_d − η_p as the controller saw it
    saturated: np.ndarray  # (S,) bool
    reference: np.ndarray  # (S, 6) η_d
    result: BatchResult


def lane_params(vehicle: Vehicle, x: np.ndarray, ensemble: Ensemble, health: ThrusterHealth,
                known: ThrusterHealth, x0: np.ndarray, thrust0: ArrayLike | None = None,
                w0: ArrayLike | None = None, angles0: ArrayLike | None = None) -> LaneParams:
    """The kernels' LaneParams for genome rows ``x`` (P, G) on ``ensemble`` (K members).

    ``health`` is the truth (angles the thrusters really hold, efficiencies),
    ``known`` what the allocator believes (its B uses known angles and
    efficiencies). ``x0`` (P, 12), ``thrust0`` (P, N) (None: start at the first
    command) and ``w0`` (P, 6) (None: zero) are per candidate. ``angles0`` (P, 2N)
    rad, when given, are the thrusters' angles at the start (azimuths, then
    elevations), from which the servos slew to the configuration's; the allocator
    then follows the measured (true) angles, as the allocator node does, and
    ``known`` only gives it the efficiencies. None: the configuration's angles
    from t = 0 (no slew).
    """
    t = vehicle.thrusters
    n = t.n
    k = ensemble.size
    az, el = x[:, :n], x[:, n:2 * n]
    az_t, el_t = health.angles(az, el)
    az_a, el_a = known.angles(az, el) if angles0 is None else (az_t, el_t)
    b_truth = control_matrix(t.positions, az_t, el_t)
    b_alloc = control_matrix(t.positions, az_a, el_a) * known.efficiency
    pm, h = allocation_matrices(b_alloc, vehicle.allocation_weights)
    kp, kd = x[:, 2 * n:2 * n + 6], x[:, 2 * n + 6:2 * n + 12]
    ki = x[:, 2 * n + 12:2 * n + 18] * kp * kd
    rp = x[:, 2 * n + 18:2 * n + 21]
    p = x.shape[0]
    eff = np.tile(ensemble.thrust_factors(), (p, 1)) * health.efficiency
    thrust0 = np.full((p, n), np.nan) if thrust0 is None else np.broadcast_to(thrust0, (p, n))
    w0 = np.zeros((p, 6)) if w0 is None else np.broadcast_to(w0, (p, 6))
    if angles0 is None:
        a0 = np.full((p, 2 * n), np.nan)
    else:
        a0 = np.broadcast_to(np.asarray(angles0, dtype=float), (p, 2 * n))
        a0 = np.hstack(health.angles(a0[:, :n], a0[:, n:]))  # a stuck servo stays put

    def rep(a):
        return np.ascontiguousarray(np.repeat(np.asarray(a, dtype=float), k, axis=0))

    return LaneParams(member=np.tile(np.arange(k, dtype=np.int64), p), B_alloc=rep(b_alloc),
                      Pm=rep(pm), H=rep(h), B_truth=rep(b_truth), eff=np.ascontiguousarray(eff),
                      kp=rep(kp), kd=rep(kd), ki=rep(ki), rp=rep(rp), x0=rep(x0),
                      thrust0=rep(thrust0), w0=rep(w0), angles0=rep(a0),
                      angles=rep(np.hstack([az_t, el_t])),
                      eff_known=rep(np.broadcast_to(known.efficiency, (p, n))))


def _kernel_default():
    try:
        from . import vkernels  # noqa: F401 - the population-vectorised kernel
    except ImportError:
        return "scalar"
    return "vector"


class Rollout:
    """Compiled closed-loop simulation of one vehicle on one task, for many lanes.

    ``kernel`` is ``"scalar"`` (``kernels.rollout_batch``, one lane per thread
    iteration), ``"vector"`` (``vkernels``, lanes in SIMD registers) or
    ``"auto"`` (the vectorised one when it is there). Both compute the same.
    """

    def __init__(self, vehicle: Vehicle, task: Task, parallel: bool = True, kernel: str = "auto"):
        self.vehicle = vehicle
        self.task = task
        self.nominal = plant_params(vehicle)
        self.ctrl = control_params(vehicle)
        ref_p, ref_v, ref_a = (np.ascontiguousarray(a) for a in task.reference())
        self.ref = TaskRef(ref_p=ref_p, ref_v=ref_v, ref_a=ref_a,
                           v_c=np.ascontiguousarray(task.current, dtype=float),
                           dt=float(task.dt))
        self.parallel = parallel
        if kernel not in ("auto", "scalar", "vector"):
            raise ValueError(f"kernel: must be auto, scalar or vector, got {kernel!r}")
        self.kernel = _kernel_default() if kernel == "auto" else kernel
        self._truths: dict[int, tuple[Ensemble, Truth]] = {}

    @property
    def steps(self) -> int:
        """Control steps of the task."""
        return self.ref.ref_p.shape[0]

    def truth(self, ensemble: Ensemble) -> Truth:
        """The kernels' Truth of ``ensemble`` for this task (cached per ensemble)."""
        key = id(ensemble)
        hit = self._truths.get(key)
        if hit is None or hit[0] is not ensemble:
            hit = self._truths[key] = (ensemble, ensemble.truth(self.vehicle, self.task))
        return hit[1]

    @overload
    def run(self, configs: _Candidates, x0: ArrayLike | None = ...,
            log_index: Literal[-1] = ..., ise_limit: float = ...,
            ensemble: Ensemble | None = ..., health: ThrusterHealth | None = ...,
            known_health: ThrusterHealth | None = ..., thrust0: ArrayLike | None = ...,
            w0: ArrayLike | None = ..., angles0: ArrayLike | None = ...,
            stop: np.ndarray | None = ...) -> BatchResult: ...
    @overload
    def run(self, configs: _Candidates, x0: ArrayLike | None = ..., log_index: int = ...,
            ise_limit: float = ..., ensemble: Ensemble | None = ...,
            health: ThrusterHealth | None = ..., known_health: ThrusterHealth | None = ...,
            thrust0: ArrayLike | None = ..., w0: ArrayLike | None = ...,
            angles0: ArrayLike | None = ..., stop: np.ndarray | None = ...
            ) -> BatchResult | Trace: ...

    def run(self, configs: _Candidates, x0: ArrayLike | None = None, log_index: int = -1,
            ise_limit: float = np.inf, ensemble: Ensemble | None = None,
            health: ThrusterHealth | None = None, known_health: ThrusterHealth | None = None,
            thrust0: ArrayLike | None = None, w0: ArrayLike | None = None,
            angles0: ArrayLike | None = None, stop: np.ndarray | None = None
            ) -> BatchResult | Trace:
        """Simulate candidates (configurations or genome rows) on every ensemble member.

        ``x0`` (12,) or (P, 12) is the initial (η, ν); by default each candidate
        starts with its own tracking point on the reference. ``health`` is the
        thrusters' true health, ``known_health`` what the allocator assumes
        (default: the truth). A lane whose ∫e² dt passes ``ise_limit`` is stopped
        there (``truncated``). ``angles0`` (2N,) or (P, 2N), rad: the thrusters'
        angles at the start (azimuths, then elevations; e.g. the previous task's),
        from which the servos slew to each candidate's at the members' servo rates
        (``lane_params``; None: the candidates' angles from t = 0). With
        ``log_index`` >= 0 that lane's trace is returned (``Trace``) instead of
        the batch result. ``stop`` (int64 (1,)) is a flag another thread may set
        while the batch runs (a deadline, a cancel): the lanes then end within
        ``kernels.STOP_EVERY`` steps, marked ``stopped``.
        """
        n = self.vehicle.thrusters.n
        x = genome_matrix(configs, n)
        p = x.shape[0]
        if angles0 is not None:
            a = np.asarray(angles0, dtype=float)
            if a.shape not in ((2 * n,), (p, 2 * n)) or not np.all(np.isfinite(a)):
                raise ValueError(f"angles0: needs {2 * n} finite angles (rad) per candidate, "
                                 f"got shape {a.shape}")
        ensemble = ensemble or Ensemble.nominal(n)
        health = health or ThrusterHealth.healthy(n)
        known = known_health or health
        if x0 is None:
            x0s = initial_state(self.task, x[:, 2 * n + 18:2 * n + 21])
        else:
            x0s = np.broadcast_to(np.asarray(x0, dtype=float), (p, 12))
        lanes = lane_params(self.vehicle, x, ensemble, health, known, x0s, thrust0, w0,
                            angles0)
        truth = self.truth(ensemble)
        n_lanes = lanes.B_alloc.shape[0]
        out = np.zeros((n_lanes, kernels.OUT_FIELDS))
        final = np.zeros((n_lanes, 12 + n + 6))
        s = self.steps if log_index >= 0 else 1
        logs = (np.zeros((s, 12 + n)), np.zeros((s, n)), np.zeros((s, 6)), np.zeros((s, 6)),
                np.zeros((s, 6)), np.zeros(s, dtype=np.bool_))
        stop = kernels.no_stop() if stop is None else stop
        threads = numba.get_num_threads()
        if not self.parallel:
            numba.set_num_threads(1)
        try:
            if self.kernel == "vector" and log_index < 0:
                from . import vkernels

                vkernels.rollout_lanes(self.ref, self.nominal, self.ctrl, truth, lanes,
                                       float(ise_limit), out, final, stop=stop)
            else:
                kernels.rollout_batch(self.ref, self.nominal, self.ctrl, truth, lanes,
                                      float(ise_limit), out, final, log_index, *logs, stop)
        finally:
            numba.set_num_threads(threads)
        result = self._result(out, final, ensemble.size)
        if log_index < 0:
            return result
        return self._trace(result, logs, log_index)

    def _result(self, out: np.ndarray, final: np.ndarray, members: int) -> BatchResult:
        duration = self.steps * self.task.dt
        done = out[:, kernels.OUT_DONE]
        status = out[:, kernels.OUT_STATUS]
        return BatchResult(
            ise=out[:, kernels.OUT_ISE].copy(),
            rms=np.sqrt(out[:, kernels.OUT_ISE] / duration),
            energy=out[:, kernels.OUT_ENERGY].copy(),
            saturation=out[:, kernels.OUT_SAT] / np.maximum(done, 1),
            diverged=status == kernels.STATUS_DIVERGED,
            truncated=status == kernels.STATUS_TRUNCATED,
            steps_done=done.astype(int),
            final=final,
            duration=duration,
            rms_origin=np.sqrt(out[:, kernels.OUT_ISE_ORIGIN] / duration),
            rms_bow=np.sqrt(out[:, kernels.OUT_ISE_BOW] / duration),
            max_roll=out[:, kernels.OUT_MAX_ROLL].copy(),
            max_pitch=out[:, kernels.OUT_MAX_PITCH].copy(),
            max_error=out[:, kernels.OUT_MAX_ERROR].copy(),
            members=members,
            stopped=status == kernels.STATUS_STOPPED,
        )

    def _trace(self, result: BatchResult, logs: tuple[np.ndarray, ...], c: int) -> Trace:
        log_x, log_u, log_tau_d, log_tau, log_err, log_sat = logs
        k = int(result.steps_done[c])
        n = self.vehicle.thrusters.n
        return Trace(t=np.arange(k) * self.task.dt, eta=log_x[:k, :6], nu=log_x[:k, 6:12],
                     thrust=log_x[:k, 12:12 + n], command=log_u[:k], tau_d=log_tau_d[:k],
                     tau=log_tau[:k], error=log_err[:k], saturated=log_sat[:k],
                     reference=self.ref.ref_p[:k], result=result)


def simulate(vehicle: Vehicle, task: Task, config: PropulsionConfig,
             x0: ArrayLike | None = None, **kwargs: Any) -> Trace:
    """Trace of one configuration on one task (``Rollout.run`` keywords pass through)."""
    # With log_index 0 (>= 0) run returns the lane's Trace, never a BatchResult.
    return cast(Trace, Rollout(vehicle, task, parallel=False, kernel="scalar").run(
        [config], x0=x0, log_index=0, **kwargs))


def reference_rollout(vehicle: Vehicle, task: Task, config: PropulsionConfig,
                      x0: ArrayLike | None = None, steps: int | None = None,
                      perturbation: Perturbation | None = None,
                      health: ThrusterHealth | None = None,
                      known_health: ThrusterHealth | None = None,
                      noise: np.ndarray | None = None,
                      angles0: ArrayLike | None = None) -> tuple[float, float, np.ndarray]:
    """The same closed loop in plain numpy, one vehicle, one step at a time: the oracle.

    Uses ``vehicle.dynamics`` and ``control.computed_torque`` (matrix form) on
    the perturbed truth and the nominal model, the exact thrust lag written out
    here (its time constant times the perturbation's factor), and the allocation
    algorithm run as ordinary Python. ``noise`` (S, 12) is added to the measured
    state. ``angles0`` (2N,) rad: the thrusters start there and slew to the
    configuration's angles (the servo law of ``kernels``, written out here, at the
    perturbation's servo rate), B and the allocation matrices rebuilt from each
    step's angles, the allocator following the true angles. Returns (ise, energy,
    final state (12 + N + 6,): η, ν, T, w).
    """
    from .control import computed_torque

    n = vehicle.thrusters.n
    t = vehicle.thrusters
    perturbation = perturbation or Perturbation.nominal(n)
    health = health or ThrusterHealth.healthy(n)
    known = known_health or health
    truth = perturbation.apply(vehicle)
    config_row = config.to_vector()
    az_t, el_t = health.angles(config.azimuth, config.elevation)
    az_a, el_a = known.angles(config.azimuth, config.elevation)
    if angles0 is not None:
        az_a, el_a = az_t, el_t  # the allocator follows the measured angles
    b_truth = control_matrix(t.positions, az_t, el_t)
    b_alloc = control_matrix(t.positions, az_a, el_a) * known.efficiency
    pm, h = allocation_matrices(b_alloc, vehicle.allocation_weights)
    fixed = (b_truth, b_alloc, pm, h)
    target = np.r_[az_t, el_t]
    angles = None
    if angles0 is not None:
        a0 = np.asarray(angles0, dtype=float)
        angles = np.r_[health.angles(a0[:n], a0[n:])]
        if np.array_equal(angles, target):
            angles = None
    servo_gain = 1.0 - np.exp(-task.dt / t.servo_time_constant)
    servo_limit = t.max_rate * perturbation.servo_rate * task.dt

    def servo(a):
        """B_truth, B_alloc, Pm, H at angles ``a`` (2N,)."""
        bt = control_matrix(t.positions, a[:n], a[n:])
        ba = bt * known.efficiency
        return (bt, ba, *allocation_matrices(ba, vehicle.allocation_weights))

    if angles is not None:
        b_truth, b_alloc, pm, h = servo(angles)
    kp, kd, ki, rp = config.kp, config.kd, config.ki, config.tracking_point
    assert np.allclose(config_row[2 * n + 12:2 * n + 18] * kp * kd, ki)
    eff = health.efficiency * perturbation.thrust
    ref_p, ref_v, ref_a = task.reference()
    steps = ref_p.shape[0] if steps is None else steps
    x = np.zeros(12 + n)
    x[:12] = initial_state(task, rp) if x0 is None else x0
    w = np.zeros(6)
    alloc = kernels.allocate.py_func
    scratch = (np.empty(n), np.empty(n), np.zeros(n, dtype=np.int64),
               np.empty(n, dtype=np.int64), np.empty(n), np.empty((n, n)), np.empty(n))
    u = scratch[0]
    k_f, k_r = t.power_coefficients(vehicle.rho)
    dt = task.dt
    v_est = np.asarray(task.current, dtype=float)
    v_true = v_est + perturbation.current_error
    tau_t = t.time_constant * perturbation.time_constant

    def body(state, wrench):
        eta_dot, nu_dot = truth.dynamics(state[:6], state[6:12], wrench, v_true)
        return np.r_[eta_dot, nu_dot]

    ise = energy = 0.0
    for k in range(steps):
        meas = x[:12] + (noise[k] if noise is not None else 0.0)
        tau_d, e = computed_torque(vehicle, meas[:6], meas[6:12], ref_p[k], ref_v[k], ref_a[k],
                                   kp, kd, rp, v_est, w=w)
        sat = alloc(tau_d, b_alloc, pm, h, vehicle.allocation_weights, t.u_min, t.u_max, n,
                    *scratch)
        cmd = u.copy()
        if k == 0:
            x[12:] = eff * cmd
        # Truth error at the tracking point: (p + R r_p) − ref.
        pose = x[:3] + Rzyx(*x[3:6]) @ rp
        ise += (np.sum((pose - ref_p[k, :3]) ** 2)
                + (HEADING_SCALE * float(wrap_angle(ref_p[k, 5] - x[5]))) ** 2) * dt
        thrust = x[12:]
        energy += np.sum(np.where(thrust >= 0, k_f, k_r) * np.abs(thrust) ** 1.5) * dt
        if not sat:
            w = np.clip(w + ki * e * dt, -vehicle.integral_limit, vehicle.integral_limit)
        # Exact lag: T(s) = a + (T0 − a) exp(−s/τ); RK4 stages at s = 0, dt/2, dt/2, dt.
        a = eff * cmd
        t0 = thrust.copy()

        def wrench_at(s, a=a, t0=t0, b_truth=b_truth):
            return b_truth @ (a + (t0 - a) * np.exp(-s / tau_t))

        y = x[:12]
        k1 = body(y, wrench_at(0.0))
        k2 = body(y + 0.5 * dt * k1, wrench_at(0.5 * dt))
        k3 = body(y + 0.5 * dt * k2, wrench_at(0.5 * dt))
        k4 = body(y + dt * k3, wrench_at(dt))
        x = np.r_[y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), a + (t0 - a) * np.exp(-dt / tau_t)]
        if angles is not None:
            angles = angles + np.clip((target - angles) * servo_gain, -servo_limit, servo_limit)
            if np.all(np.abs(target - angles) <= kernels.SERVO_SETTLED):
                angles = None
                b_truth, b_alloc, pm, h = fixed
            else:
                b_truth, b_alloc, pm, h = servo(angles)
    return ise, energy, np.r_[x, w]
