"""One simulated vehicle stepped in time: the truth plant, its servos, faults and sensors.

The simulator node's model: the very equations the optimiser's rollout
integrates (``kernels.rk4_step`` with the exact thrust lag), on the *truth*
parameters (``uncertainty.Perturbation`` of the nominal vehicle), plus what the
rollout leaves out because a configuration is fixed there — the thruster
orientation servos. Each angle follows its target as a rate-limited
first-order servo (seed paper, Section 2: a reconfiguration takes time on
hardware):

    α̇ = sat_{±ω_max}((α* − α) / τ_s)

Over one step the angle moves by the exact first-order response
(α* − α)(1 − e^{−dt/τ_s}) when that is within the rate limit, else by
±ω_max dt; a stuck servo (``faults``) does not move. B(α, β) is rebuilt from
the angles at the start of every step and held over the RK4 step, exactly as
the rollout holds the configuration's B, so with angles at rest the two
integrate the same closed loop step for step.

``ControlLaw`` is the controller node's computed torque on the *nominal* model
with its integral action; ``NodeChain`` steps law, allocator, fault detector
and plant in-process, as the distributed loop does (tests and studies).

Frames and units: η NED (m, rad), ν body FRD (m/s, rad/s), T N, angles rad.
"""

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .allocation import Allocator
from .configuration import PropulsionConfig
from .faults import FaultDetector, ThrusterFault, ThrusterHealth
from .math3d import Rzyx, wrap_angle
from .packs import HEADING_SCALE, control_params, plant_params
from .tasks import Task
from .thrusters import control_matrix
from .uncertainty import Perturbation
from .vehicle import Vehicle


class Plant:
    """A vehicle's true state advanced by fixed steps of ``dt`` s under thrust commands.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal model and thrusters (``vehicle.load_vehicle``).
    dt : float
        Step, s (> 0).
    azimuth, elevation : array_like (N,)
        Initial thruster angles, rad; they are also the first servo targets.
    current : array_like (3,)
        Planned ocean current, NED, m/s; the true one adds the perturbation's error.
    perturbation : Perturbation, optional
        How the truth differs from the nominal model (default: it does not).
        Its ``noise_seed`` >= 0 makes ``measured()`` add the vehicle file's sensor noise.
    """

    def __init__(self, vehicle: Vehicle, dt: float, azimuth: ArrayLike, elevation: ArrayLike,
                 current: ArrayLike = (0.0, 0.0, 0.0), perturbation: Perturbation | None = None):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a number > 0 s, got {dt!r}")
        self.vehicle = vehicle
        self.thrusters = vehicle.thrusters
        n = self.n = self.thrusters.n
        self.dt = float(dt)
        self.ctrl = control_params(vehicle)
        self.x = np.zeros(12 + n)
        self._scratch = [np.zeros(12) for _ in range(5)] + [np.zeros(6) for _ in range(3)]
        self._u = np.zeros(n)
        self.v_c = np.zeros(3)
        self.v_c_planned = np.zeros(3)
        self.health = ThrusterHealth.healthy(n)
        self.set_perturbation(perturbation or Perturbation.nominal(n))
        self.set_current(current)
        self.azimuth = np.zeros(n)
        self.elevation = np.zeros(n)
        self.azimuth_rate = np.zeros(n)
        self.elevation_rate = np.zeros(n)
        self.reset(np.zeros(6), azimuth=azimuth, elevation=elevation)

    # -- truth -----------------------------------------------------------------------
    def set_perturbation(self, perturbation: Perturbation) -> None:
        """Let the truth be ``perturbation`` of the nominal vehicle (from the next step)."""
        if perturbation.thrust.shape != (self.n,):
            raise ValueError(f"perturbation.thrust: needs {self.n} factors, got "
                             f"{perturbation.thrust.tolist()}")
        self.perturbation = perturbation
        # The truth's thrust lag (and, in _servo, its servo rate): the perturbation's factors.
        tau_t = self.ctrl.tau_t * perturbation.time_constant
        self._e_half = math.exp(-0.5 * self.dt / tau_t)
        self._e_full = math.exp(-self.dt / tau_t)
        p = plant_params(perturbation.apply(self.vehicle))
        self._truth = (p.Minv, p.Io, p.added_mass, p.d_lin, p.d_quad, p.r_g, p.r_b, p.m, p.W,
                       p.B)
        sigma = self.vehicle.uncertainty.sensor_noise.sigma
        self._noise_sigma = sigma if perturbation.noise_seed >= 0 and np.any(sigma > 0) \
            else None
        self._noise_rng = np.random.default_rng(max(perturbation.noise_seed, 0))
        self._noise_k = -1
        self._noise = np.zeros(12)
        self.set_current(self.v_c_planned)

    @property
    def efficiency(self) -> np.ndarray:
        """True thrust efficiency per thruster: fault × thrust-coefficient factor."""
        return self.health.efficiency * self.perturbation.thrust

    # -- state -------------------------------------------------------------------------
    @property
    def eta(self) -> np.ndarray:
        """True pose (x, y, z, φ, θ, ψ), NED, m and rad (a copy)."""
        return self.x[0:6].copy()

    @property
    def nu(self) -> np.ndarray:
        """True body velocity (u, v, w, p, q, r), FRD, m/s and rad/s (a copy)."""
        return self.x[6:12].copy()

    @property
    def thrust(self) -> np.ndarray:
        """Actual thrusts, N (a copy)."""
        return self.x[12:].copy()

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return self.k * self.dt

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """(η, ν) as the navigation sensors report them: the truth plus white noise.

        The noise of step k is drawn once (repeated calls agree), from the
        perturbation's noise seed, so a run is reproducible.
        """
        if self._noise_sigma is None:
            return self.x[0:6].copy(), self.x[6:12].copy()
        if self._noise_k != self.k:
            self._noise = self._noise_rng.standard_normal(12) * self._noise_sigma
            self._noise_k = self.k
        m = self.x[:12] + self._noise
        m[3:6] = wrap_angle(m[3:6])
        return m[0:6], m[6:12]

    def _angles(self, azimuth, elevation, what):
        az = np.array(azimuth, dtype=float).reshape(-1)
        el = np.array(elevation, dtype=float).reshape(-1)
        for key, value in ((f"{what} azimuth", az), (f"{what} elevation", el)):
            if value.shape != (self.n,) or not np.isfinite(value).all():
                raise ValueError(f"{key}: needs {self.n} finite angles (rad), got "
                                 f"{value.tolist()}")
        return self.thrusters.clip_angles(az, el)

    def reset(self, eta: ArrayLike, nu: ArrayLike | None = None, thrust: ArrayLike | None = None,
              azimuth: ArrayLike | None = None, elevation: ArrayLike | None = None) -> None:
        """Put the vehicle at ``eta`` (6,) with ``nu`` (6,), thrusts and angles; time 0.

        Angles default to the current ones and become the servo targets too.
        Faults stay (``clear_fault`` repairs).
        """
        eta = np.array(eta, dtype=float).reshape(-1)
        nu = np.zeros(6) if nu is None else np.array(nu, dtype=float).reshape(-1)
        thrust = np.zeros(self.n) if thrust is None else np.array(thrust, dtype=float)
        for key, value, size in (("eta", eta, 6), ("nu", nu, 6), ("thrust", thrust, self.n)):
            if value.shape != (size,) or not np.isfinite(value).all():
                raise ValueError(f"{key}: needs {size} finite numbers, got {value.tolist()}")
        az, el = self._angles(self.azimuth if azimuth is None else azimuth,
                              self.elevation if elevation is None else elevation, "initial")
        az, el = self.health.angles(az, el)
        self.x[0:6] = eta
        self.x[6:12] = nu
        self.x[12:] = np.clip(thrust, self.thrusters.u_min, self.thrusters.u_max)
        self.azimuth, self.elevation = az.copy(), el.copy()
        self.azimuth_target, self.elevation_target = az.copy(), el.copy()
        self.azimuth_rate[:] = 0.0
        self.elevation_rate[:] = 0.0
        self._u[:] = self.x[12:]
        self.k = 0
        self._noise_k = -1
        self._rebuild_b()

    def set_angle_targets(self, azimuth: ArrayLike, elevation: ArrayLike) -> None:
        """New servo targets (rad), clipped into the thrusters' bounds."""
        az, el = self._angles(azimuth, elevation, "target")
        self.azimuth_target, self.elevation_target = az, el

    def set_current(self, v_c: ArrayLike) -> None:
        """Planned ocean current, NED, m/s (3,); the truth adds the perturbation's error."""
        v = np.array(v_c, dtype=float).reshape(-1)
        if v.shape != (3,) or not np.isfinite(v).all():
            raise ValueError(f"current: needs 3 finite numbers (m/s), got {v.tolist()}")
        self.v_c_planned = v
        self.v_c = np.ascontiguousarray(v + self.perturbation.current_error)

    def _rebuild_b(self):
        self.B = np.ascontiguousarray(control_matrix(self.thrusters.positions, self.azimuth,
                                                     self.elevation))

    def angles_reached(self, tolerance: float) -> bool:
        """True when every angle is within ``tolerance`` rad of its target (stuck ones aside)."""
        free = ~self.health.stuck
        return bool(np.all(np.abs(self.azimuth - self.azimuth_target)[free] <= tolerance)
                    and np.all(np.abs(self.elevation - self.elevation_target)[free]
                               <= tolerance))

    # -- faults --------------------------------------------------------------------------
    def inject_fault(self, fault: ThrusterFault) -> int:
        """Apply ``faults.ThrusterFault`` now; returns the thruster's index."""
        if fault.thruster not in self.thrusters.names:
            raise ValueError(f"thruster: no thruster {fault.thruster!r} (thrusters: "
                             f"{', '.join(self.thrusters.names)})")
        i = self.thrusters.names.index(fault.thruster)
        self.health = self.health.with_fault(i, fault, self.azimuth[i], self.elevation[i])
        self.azimuth, self.elevation = self.health.angles(self.azimuth, self.elevation)
        self._rebuild_b()
        return i

    def clear_fault(self, name: str) -> int:
        """Repair thruster ``name``; returns its index."""
        if name not in self.thrusters.names:
            raise ValueError(f"thruster: no thruster {name!r} (thrusters: "
                             f"{', '.join(self.thrusters.names)})")
        i = self.thrusters.names.index(name)
        self.health = self.health.cleared(i)
        return i

    # -- stepping ------------------------------------------------------------------------
    def _servo(self, angle, target, rate):
        """Advance ``angle`` toward ``target`` over dt (rate-limited first order), in place."""
        t = self.thrusters
        step = (target - angle) * (1.0 - math.exp(-self.dt / t.servo_time_constant))
        limit = t.max_rate * self.perturbation.servo_rate * self.dt
        np.clip(step, -limit, limit, out=step)
        step[self.health.stuck] = 0.0
        rate[:] = step / self.dt
        angle += step

    def step(self, u_cmd: ArrayLike) -> None:
        """Advance one step of dt with thrust commands ``u_cmd`` (N,) held; returns None.

        The commands are clipped into the thrust bounds (what an ESC does).
        """
        u = np.asarray(u_cmd, dtype=float)
        if u.shape != (self.n,) or not np.isfinite(u).all():
            raise ValueError(f"thrust command: needs {self.n} finite thrusts (N), got "
                             f"{np.ravel(u).tolist()}")
        np.clip(u, self.thrusters.u_min, self.thrusters.u_max, out=self._u)
        eff = np.ascontiguousarray(self.efficiency)
        k1, k2, k3, k4, xt, tau0, taua, tau = self._scratch
        body = self.x[:12]
        thrust = self.x[12:]
        kernels.thrust_wrenches(self.B, thrust, self._u, eff, self.n, tau0, taua)
        kernels.rk4_step(body, tau0, taua, self._e_half, self._e_full, self.v_c, self.dt,
                         *self._truth, k1, k2, k3, k4, xt, tau)
        kernels.lag_thrust(thrust, self._u, eff, self._e_full, self.n)
        before = np.concatenate([self.azimuth, self.elevation])
        self._servo(self.azimuth, self.azimuth_target, self.azimuth_rate)
        self._servo(self.elevation, self.elevation_target, self.elevation_rate)
        # B only when an angle changed: near its target a servo's step falls below half
        # an ulp of the angle, which then stays put while the step (its rate) is not 0.
        if not (np.array_equal(before[:self.n], self.azimuth)
                and np.array_equal(before[self.n:], self.elevation)):
            self._rebuild_b()
        self.k += 1

    def diverged(self) -> bool:
        """True when the state left the range the model is meant for (or is not finite)."""
        x = self.x
        return bool(not np.isfinite(x).all()
                    or np.any(np.abs(x[6:12]) > kernels.DIVERGENCE_SPEED))


class ControlLaw:
    """Computed torque with integral action on the nominal model, as in the rollout.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal model.
    """

    def __init__(self, vehicle: Vehicle):
        self.params = plant_params(vehicle)
        self.integral_limit = np.ascontiguousarray(vehicle.integral_limit, dtype=float)
        self.tau_d = np.zeros(6)
        self.err = np.zeros(6)
        self._scratch = (np.zeros((3, 3)), np.zeros(6), np.zeros(6), np.zeros((2, 3)),
                         np.zeros(6))

    def __call__(self, eta: ArrayLike, nu: ArrayLike, ref_p: ArrayLike, ref_v: ArrayLike,
                 ref_a: ArrayLike, kp: ArrayLike, kd: ArrayLike, r_p: ArrayLike,
                 v_c: ArrayLike = (0.0, 0.0, 0.0),
                 w: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Desired body wrench τ_d (6,, N and N m) and error e = η_d − η_p (6,); copies.

        ``eta`` NED pose, ``nu`` body velocity, ``ref_*`` the tracking point's
        reference pose, rate and acceleration (6,), gains (6,), ``r_p`` (3,) m,
        ``v_c`` the controller's estimate of the NED current, m/s, ``w`` (6,)
        the integral acceleration (None: zero).
        """
        def c(a):
            return np.ascontiguousarray(a, dtype=float)

        p = self.params
        kernels.computed_torque(c(eta), c(nu), c(ref_p), c(ref_v), c(ref_a), c(kp), c(kd),
                                c(np.zeros(6) if w is None else w), c(r_p), c(v_c), p.M, p.Io,
                                p.added_mass, p.d_lin, p.d_quad, p.r_g, p.r_b, p.m, p.W, p.B,
                                self.tau_d, self.err, *self._scratch)
        return self.tau_d.copy(), self.err.copy()

    def integrate(self, w: ArrayLike, err: ArrayLike, ki: ArrayLike, dt: float,
                  saturated: bool) -> np.ndarray:
        """Integral acceleration after a step (a copy): frozen when ``saturated``, clamped."""
        out = np.array(w, dtype=float)
        kernels.integrate(out, np.ascontiguousarray(err, dtype=float),
                          np.ascontiguousarray(ki, dtype=float), float(dt), bool(saturated),
                          self.integral_limit)
        return out


def tracking_error(eta: ArrayLike, r_p: ArrayLike, ref_p: ArrayLike) -> np.ndarray:
    """Error e = η_d − η_p (6,) of body point ``r_p`` (yaw, roll, pitch wrapped)."""
    eta = np.asarray(eta, dtype=float)
    R = Rzyx(eta[3], eta[4], eta[5])  # noqa: N806
    # np.concatenate, not np.r_ (whose index-trick parsing cost the supervisor 7 µs a step)
    e = np.asarray(ref_p, dtype=float) - np.concatenate(
        (eta[:3] + R @ np.asarray(r_p, dtype=float), eta[3:]))
    e[3:] = wrap_angle(e[3:])
    return e


class TaskMetrics:
    """Running tracking and energy metrics of one task, with the rollout's definitions.

    ``ise`` = Σ (‖e_p‖² + (ℓ e_ψ)²) dt (m² s), ``energy`` = Σ Σ_i P(T_i) dt (J)
    over the control steps, evaluated on the state at the start of each step,
    exactly as ``kernels._rollout_one`` accumulates them.
    """

    def __init__(self, vehicle: Vehicle, dt: float):
        self.thrusters = vehicle.thrusters
        self.rho = vehicle.rho
        self.dt = float(dt)
        self.ise = 0.0
        self.energy = 0.0
        self.steps = 0
        self.max_error = 0.0
        self.saturated_steps = 0

    def add(self, error: ArrayLike, thrust: ArrayLike, saturated: bool = False) -> None:
        """Account one control step: ``error`` (6,) η_d − η_p, actual ``thrust`` (N,) N."""
        e = np.asarray(error, dtype=float)
        e2 = float(e[0] ** 2 + e[1] ** 2 + e[2] ** 2 + (HEADING_SCALE * e[5]) ** 2)
        self.ise += e2 * self.dt
        self.energy += float(np.sum(self.thrusters.power(thrust, self.rho))) * self.dt
        self.steps += 1
        self.max_error = max(self.max_error, math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2))
        self.saturated_steps += int(bool(saturated))

    @property
    def rms(self) -> float:
        """√(ise / T), m, T = steps · dt."""
        return math.sqrt(self.ise / (self.steps * self.dt)) if self.steps else 0.0


class NodeChain:
    """The node chain in-process, one step at a time: law -> allocator -> plant.

    As the ROS loop runs it: controller with integral action, allocator following
    the measured angles and the detected health, fault detector on the thruster
    feedback.

    Parameters
    ----------
    vehicle : Vehicle
        Nominal model (controller, allocator, detector).
    task : Task
        Its dt and current; the reference is given per step to ``step``.
    config : PropulsionConfig
        Configuration in use (angles as servo targets, gains, tracking point).
    x0 : array_like (12,)
        Initial true (η, ν).
    thrust0 : array_like (N,), optional
        Initial thrust; None: the thrust starts at the first command (the rollout's convention).
    perturbation : Perturbation, optional
        The truth (default: the nominal model).
    detect : bool
        Run the fault detector and let the allocator drop what it declares.
    """

    def __init__(self, vehicle: Vehicle, task: Task, config: PropulsionConfig, x0: ArrayLike,
                 thrust0: ArrayLike | None = None, perturbation: Perturbation | None = None,
                 w0: ArrayLike | None = None, detect: bool = False):
        self.vehicle = vehicle
        self.task = task
        self.plant = Plant(vehicle, task.dt, config.azimuth, config.elevation, task.current,
                           perturbation)
        x0 = np.asarray(x0, dtype=float)
        self.plant.reset(x0[:6], x0[6:12], thrust=thrust0)
        self._thrust_at_command = thrust0 is None
        self.law = ControlLaw(vehicle)
        self.allocator = Allocator(vehicle.thrusters, vehicle.allocation_weights,
                                   self.plant.azimuth, self.plant.elevation)
        self.detector = FaultDetector(vehicle.thrusters, task.dt) if detect else None
        self.known = ThrusterHealth.healthy(vehicle.thrusters.n)
        self.config = config
        self.w = np.zeros(6) if w0 is None else np.array(w0, dtype=float)
        self.metrics = TaskMetrics(vehicle, task.dt)
        self.detections: list[tuple[int, int, ThrusterFault]] = []  # (step, index, fault)
        # The thrust command of the last step, N.
        self.last_command: np.ndarray | None = None
        # (true error, thrust at the step's start, saturated) of the last step.
        self.last: tuple[np.ndarray, np.ndarray, bool] | None = None
        self.k = 0

    def apply(self, config: PropulsionConfig) -> None:
        """Reconfigure live: new servo targets and gains (no blend: the rollout's idealisation).

        The integral restarts from zero, as in the controller node.
        """
        self.config = config
        self.w = np.zeros(6)
        self.plant.set_angle_targets(config.azimuth, config.elevation)

    def declare(self, index: int, fault: ThrusterFault) -> None:
        """Let the allocator know thruster ``index`` has ``fault`` (efficiency or stuck)."""
        p = self.plant
        self.known = self.known.with_fault(index, fault, p.azimuth[index], p.elevation[index])
        self.allocator.set_efficiency(self.known.efficiency)

    def step(self, ref_p: ArrayLike, ref_v: ArrayLike,
             ref_a: ArrayLike) -> tuple[np.ndarray, bool]:
        """One control step on the reference of this step; returns (error, saturated)."""
        p, cfg = self.plant, self.config
        if self.detector is not None:
            for i, fault in self.detector.update(self.last_command, p.thrust, p.azimuth,
                                                 p.elevation, p.azimuth_target,
                                                 p.elevation_target):
                self.detections.append((self.k, i, fault))
                self.declare(i, fault)
        if (np.max(np.abs(p.azimuth - self.allocator.azimuth)) > 0
                or np.max(np.abs(p.elevation - self.allocator.elevation)) > 0):
            self.allocator.set_angles(p.azimuth, p.elevation)
        eta_m, nu_m = p.measured()
        tau, e = self.law(eta_m, nu_m, ref_p, ref_v, ref_a, cfg.kp, cfg.kd,
                          cfg.tracking_point, self.task.current, self.w)
        result = self.allocator.solve(tau)
        if self.k == 0 and self._thrust_at_command:
            p.x[12:] = p.efficiency * result.thrust
        error = tracking_error(p.x[:6], cfg.tracking_point, ref_p)
        self.last = (error, p.x[12:].copy(), result.saturated)  # what the metrics added
        self.metrics.add(*self.last)
        self.w = self.law.integrate(self.w, e, cfg.ki, self.task.dt, result.saturated)
        p.step(result.thrust)
        self.last_command = result.thrust
        self.k += 1
        return e, result.saturated


def fly_task(vehicle: Vehicle, task: Task, config: PropulsionConfig, x0: ArrayLike,
             thrust0: ArrayLike | None = None, perturbation: Perturbation | None = None,
             w0: ArrayLike | None = None, estimate: Sequence[float] | np.ndarray | None = None
             ) -> tuple[Plant, TaskMetrics]:
    """The node chain in-process over a whole task: what the distributed loop computes.

    From state ``x0`` (12,) and thrust ``thrust0`` (N,), or, when None, the
    rollout's convention of thrust starting at its first command; ``estimate``
    the controller's current estimate (default: the task's planned current, the
    plant's). Returns (plant, TaskMetrics).
    """
    if estimate is not None:
        planned = np.asarray(task.current, dtype=float)
        p = perturbation or Perturbation.nominal(vehicle.thrusters.n)
        perturbation = replace(p, current_error=np.asarray(p.current_error, dtype=float)
                               + planned - np.asarray(estimate, dtype=float))
        task = replace(task, current=tuple(float(v) for v in estimate))
    chain = NodeChain(vehicle, task, config, x0, thrust0, perturbation, w0)
    ref_p, ref_v, ref_a = task.reference()
    for k in range(task.steps):
        chain.step(ref_p[k], ref_v[k], ref_a[k])
    return chain.plant, chain.metrics
