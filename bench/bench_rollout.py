"""Benchmark of the closed-loop rollout kernels and of the default reconfigurations.

Prints, measured in this one run on this machine (the machine may be shared:
the load average is printed at the start and the end; compare the ratios):

* vehicle-steps/s of the population-vectorised kernel (``kernel="vector"``)
  and of the scalar kernel (``kernel="scalar"``), each on all numba threads
  and on one, for three populations on the whole survey task of the
  tidal-turbine mission (its steps are printed): 64 random genomes within the
  vehicle's search bounds (most of them saturate), 64 late-GA genomes (the
  best of a short optimisation, perturbed: they rarely saturate) and the 64 random ones on the
  K = 8 ensemble of the robust search (512 lanes, sensor noise). Kernels are
  timed alternately through ``Rollout.run`` (packing included), medians;
* the same for a plain per-vehicle numpy loop of the same model written the
  straightforward way (``numpy_loop``) and for ``rollout.reference_rollout``
  (the deliberately slow oracle of the tests);
* a per-stage profile of the vectorised kernel on one thread: ns per
  lane-step spent in measurement (state trigonometry, sensor noise), control
  law, allocation (pseudo-inverse and active set), metrics with the integral
  action, and dynamics (thrust wrenches, the four RK4 stages, lag, stop
  checks). It is the kernel's own profile (``vkernels.rollout_lanes(...,
  prof=)``: the CPU's cycle counter read around each stage call, converted
  with the counter's rate measured against ``time.perf_counter``);
* how the stages compiled: packed (ymm) and scalar double-precision
  arithmetic instructions of fresh compiles of each stage;
* the default nominal reconfiguration (``optimize``, population 64,
  40 generations, survey task, seed 1) and the robust one (the same with an
  ensemble of K = 8), medians of repeats;
* the search rate against the flying rate: the robust objectives of the random
  and the late-GA populations on the survey at the mission's ``search_rate_hz``
  and at 50 Hz on the same K = 8 plants, Spearman's rho of the two rankings,
  how much worse the search rate's first is at 50 Hz than the 50 Hz best, and
  the speed-up;
* compile cost: the set-up's compile of every kernel (``tools/warm_kernels.py``
  into an empty ``NUMBA_CACHE_DIR``) and the first call in a fresh process with
  that cache warm.

Ends with one machine-readable line:
``BENCH steps_per_s=<n> scalar_steps_per_s=<n> numpy_loop_steps_per_s=<n> ratio=<x>
reconfigure_s=<s> robust_reconfigure_s=<s> search_rate_speedup=<x>
search_rate_spearman=<rho>`` (random population, all threads; the search-rate
figures of the late-GA population;
steps_per_s is the fastest kernel, ratio = steps_per_s / numpy_loop_steps_per_s).
"""

import argparse
import dataclasses
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from auv_reconfig.core import vkernels  # noqa: E402
from auv_reconfig.core.allocation import allocation_matrices  # noqa: E402
from auv_reconfig.core.faults import ThrusterHealth  # noqa: E402
from auv_reconfig.core.mission import load_mission  # noqa: E402
from auv_reconfig.core.optimizer import OptimizerSettings, Scorer, optimize  # noqa: E402
from auv_reconfig.core.rollout import (  # noqa: E402
    HEADING_SCALE,
    Rollout,
    initial_state,
    lane_params,
    reference_rollout,
)
from auv_reconfig.core.thrusters import control_matrix  # noqa: E402
from auv_reconfig.core.uncertainty import Ensemble  # noqa: E402

MISSION = REPO / "config" / "missions" / "tidal_turbine.yaml"
POPULATION = 64
FIRST_CALL = """
import sys, time
t0 = time.perf_counter()
sys.path.insert(0, {repo!r})
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.rollout import Rollout
m = load_mission({mission!r})
t1 = time.perf_counter()
Rollout(m.vehicle, m.task("survey"), kernel="vector").run([m.vehicle.baseline_configuration])
t2 = time.perf_counter()
Rollout(m.vehicle, m.task("survey"), kernel="vector").run([m.vehicle.baseline_configuration])
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


_ZERO3 = np.zeros(3)


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _rotation(phi, theta, psi):
    """R_zyx (body to NED) and T (body rates to Euler rates)."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    r = np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                  [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                  [-st, ct * sf, ct * cf]])
    t = np.array([[1.0, sf * st / ct, cf * st / ct], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])
    return r, t


class _NumpyModel:
    """The kernels' Fossen model in matrix form, one vehicle, numpy per call."""

    def __init__(self, vehicle):
        self.M = vehicle.M
        self.Minv = np.linalg.inv(vehicle.M)
        self.io = vehicle.I_o
        self.am = np.asarray(vehicle.added_mass, dtype=float)
        self.dl = np.asarray(vehicle.d_lin, dtype=float)
        self.dq = np.asarray(vehicle.d_quad, dtype=float)
        self.rg, self.rb = np.asarray(vehicle.r_g, float), np.asarray(vehicle.r_b, float)
        self.m, self.W, self.B = vehicle.m, vehicle.W, vehicle.B
        self.c = np.zeros((6, 6))

    def forces(self, r, nu_r):
        """C(ν_r) ν_r + D(ν_r) ν_r + g(η): rigid body (Fossen eq. 3.60), added mass, damping."""
        c, m = self.c, self.m
        sw, srg = _skew(nu_r[3:]), _skew(self.rg)
        a1, a2 = _skew(self.am[:3] * nu_r[:3]), _skew(self.am[3:] * nu_r[3:])
        c[:3, :3] = m * sw
        c[:3, 3:] = -m * sw @ srg - a1
        c[3:, :3] = m * srg @ sw - a1
        c[3:, 3:] = -_skew(self.io @ nu_r[3:]) - a2
        f = c @ nu_r + (self.dl + self.dq * np.abs(nu_r)) * nu_r
        # Restoring g(η) from R's last row (the NED down axis in body frame).
        down = r[2]
        f[:3] -= (self.W - self.B) * down
        f[3:] -= _skew(self.W * self.rg - self.B * self.rb) @ down
        return f

    def derivative(self, x, tau, v_c):
        r, t = _rotation(x[3], x[4], x[5])
        nu = x[6:]
        nu_c = np.concatenate((r.T @ v_c, _ZERO3))
        nu_dot = self.Minv @ (tau - self.forces(r, nu - nu_c))
        nu_dot[:3] -= _skew(nu[3:]) @ nu_c[:3]
        return np.concatenate((r @ nu[:3], t @ nu[3:], nu_dot))

    def control(self, x, ref_p, ref_v, ref_a, kp, kd, w, rp, v_c):
        """Computed torque at the tracking point (``kernels.computed_torque``); (τ_d, e)."""
        phi, theta = x[3], x[4]
        r, t = _rotation(phi, theta, x[5])
        nu, om = x[6:], x[9:]
        vp = nu[:3] + _skew(om) @ rp
        e = ref_p - np.concatenate((x[:3] + r @ rp, x[3:6]))
        e[3:] = (e[3:] + math.pi) % (2 * math.pi) - math.pi
        th_dot = t @ om
        a = ref_a + kd * (ref_v - np.concatenate((r @ vp, th_dot))) + kp * e + w
        cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        t_dot = np.array([[0.0, cf * st / ct, -sf * st / ct], [0.0, -sf, -cf],
                          [0.0, cf / ct, -sf / ct]]) * th_dot[0] + np.array(
            [[0.0, sf / ct ** 2, cf / ct ** 2], [0.0, 0.0, 0.0],
             [0.0, sf * st / ct ** 2, cf * st / ct ** 2]]) * th_dot[1]
        om_dot = np.linalg.solve(t, a[3:] - t_dot @ om)
        v_dot = r.T @ a[:3] - _skew(om_dot) @ rp - _skew(om) @ vp
        nu_c = r.T @ v_c
        acc = np.concatenate((v_dot + _skew(om) @ nu_c, om_dot))
        return self.M @ acc + self.forces(r, nu - np.concatenate((nu_c, _ZERO3))), e


def numpy_loop(vehicle, task, config, steps):
    """One vehicle in closed loop written the plain way, numpy per step. Returns ∫e² dt.

    The kernels' model in matrix form (``_NumpyModel``: M⁻¹, C(ν) from skew
    blocks, diagonal damping, restoring), the same computed-torque law and
    integral action, RK4 over (η, ν) with the exact thrust lag; allocation by
    the weighted pseudo-inverse clipped to the bounds, the integral frozen when
    it clips (simpler than the kernels' bounded least squares: where nothing
    saturates the two agree, elsewhere this flatters the baseline).
    """
    model = _NumpyModel(vehicle)
    t = vehicle.thrusters
    b = control_matrix(t.positions, config.azimuth, config.elevation)
    pm, _ = allocation_matrices(b, vehicle.allocation_weights)
    ref_p, ref_v, ref_a = task.reference()
    dt = task.dt
    e_half, e_full = math.exp(-0.5 * dt / t.time_constant), math.exp(-dt / t.time_constant)
    v_c = np.asarray(task.current, dtype=float)
    limit = vehicle.integral_limit
    rp = np.asarray(config.tracking_point, dtype=float)
    x = initial_state(task, rp)
    w = np.zeros(6)
    thrust = None
    ise = 0.0
    for k in range(steps):
        tau_d, e = model.control(x, ref_p[k], ref_v[k], ref_a[k], config.kp, config.kd, w, rp,
                                 v_c)
        u0 = pm @ tau_d
        u = np.clip(u0, t.u_min, t.u_max)
        thrust = u.copy() if thrust is None else thrust
        ise += (e[:3] @ e[:3] + (HEADING_SCALE * e[5]) ** 2) * dt
        if np.array_equal(u, u0):
            w = np.clip(w + config.ki * e * dt, -limit, limit)
        tau0, tau_a = b @ thrust, b @ u
        tau_h = tau_a + (tau0 - tau_a) * e_half
        k1 = model.derivative(x, tau0, v_c)
        k2 = model.derivative(x + 0.5 * dt * k1, tau_h, v_c)
        k3 = model.derivative(x + 0.5 * dt * k2, tau_h, v_c)
        k4 = model.derivative(x + dt * k3, tau_a + (tau0 - tau_a) * e_full, v_c)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        thrust = u + (thrust - u) * e_full
    return ise


def _idle(load):
    return ("idle before this run" if load[0] < 0.5 else
            f"NOT idle: {load[0]:.1f} runnable on {os.cpu_count()} cores, figures are low")


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _kernel_rates(vehicle, task, genomes, ensemble, repeats):
    """Vehicle-steps/s {(kernel, threads): rate}, kernels timed alternately; and one result."""
    runs = {(k, t): Rollout(vehicle, task, parallel=t > 1, kernel=k)
            for k in ("vector", "scalar") for t in (numba.config.NUMBA_NUM_THREADS, 1)}
    for r in runs.values():
        r.run(genomes[:2], ensemble=ensemble)
    times = {key: [] for key in runs}
    result = None
    for _ in range(repeats):
        for key, r in runs.items():
            t0 = time.perf_counter()
            result = r.run(genomes, ensemble=ensemble)
            times[key].append(time.perf_counter() - t0)
    steps = float(result.steps_done.sum())
    return {key: steps / statistics.median(ts) for key, ts in times.items()}, result


def _late_population(vehicle, task, rng):
    """Genomes near a good configuration: a short GA's best, perturbed by 3 % of the bounds."""
    best = optimize(vehicle, task, vehicle.baseline_configuration,
                    OptimizerSettings(population=POPULATION, generations=15, seed=1)).best
    lo, hi = vehicle.search.lower, vehicle.search.upper
    x = best.to_vector() + rng.normal(0.0, 0.03, (POPULATION, lo.size)) * (hi - lo)
    return np.clip(x, lo, hi)


def _tick_ns():
    """Nanoseconds per tick of the cycle counter the kernel profile reads."""
    cycles = numba.njit(lambda: vkernels._cycles())
    cycles()
    t0, c0 = time.perf_counter(), cycles()
    time.sleep(0.2)
    t1, c1 = time.perf_counter(), cycles()
    return (t1 - t0) * 1e9 / (c1 - c0)


def _profile(vehicle, task, genomes, ensemble, tick_ns, repeats):
    """Stage profile of the vectorised kernel on one thread (ns per lane-step) and counts."""
    rollout = Rollout(vehicle, task, kernel="vector")
    n = vehicle.thrusters.n
    healthy = ThrusterHealth.healthy(n)
    lanes = lane_params(vehicle, genomes, ensemble, healthy, healthy,
                        initial_state(task, genomes[:, 2 * n + 18:2 * n + 21]))
    truth = rollout.truth(ensemble)
    count = lanes.B_alloc.shape[0]
    out, final = np.zeros((count, 10)), np.zeros((count, 12 + n + 6))
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        best = None
        for _ in range(repeats):
            prof = np.zeros(vkernels.PROF_FIELDS)
            vkernels.rollout_lanes(rollout.ref, rollout.nominal, rollout.ctrl, truth, lanes,
                                   math.inf, out, final, prof)
            # Each stage's least time over the repeats: a preempted repeat inflates a few.
            best = prof if best is None else np.minimum(best, prof)
    finally:
        numba.set_num_threads(threads)
    lane_steps = out[:, 4].sum()
    stages = {name: best[i] * tick_ns / lane_steps for i, name in enumerate(
        ("measurement", "control law", "allocation", "metrics", "dynamics"))}
    outside = best[vkernels.PROF_OUTSIDE] / lane_steps
    busy = best[vkernels.PROF_LANE_ITERATIONS] / max(best[vkernels.PROF_ITERATIONS], 1e-9)
    return stages, outside, busy / vkernels.BLOCK


def _asm_counts(n):
    """{stage: (packed, scalar)} arithmetic instructions of fresh compiles for n thrusters."""
    nt = (0,) * n
    s = np.zeros(vkernels._nrows.py_func(n)[-1])
    stages = {"_sense": (s,), "_sense_noise": (s, np.zeros((1, 2, 12)), 0), "_command": (s,),
              "_allocate": (s, nt), "_account": (s, nt, False), "_thrust_wrenches": (s, nt),
              "_rk_first": (s,), "_rk_mid": (s, 0.5, 0.01), "_rk_last": (s,),
              "_lag_and_check": (s, nt)}
    arith = r"v(fn?m(add|sub)\d+|add|sub|mul|div|sqrt|max|min|cmp)"
    counts = {}
    for name, args in stages.items():
        fresh = numba.njit(**dict(vkernels.JIT, cache=False))(getattr(vkernels, name).py_func)
        fresh.compile(tuple(numba.typeof(a) for a in args))
        asm = next(iter(fresh.inspect_asm().values())).split("_ZN7cpython")[0]
        ops = re.findall(r"^\s+(v\w+)\s+([^\n]*)", asm, re.M)
        packed = sum(1 for op, a in ops if re.match(arith + "pd", op) and "ymm" in a)
        wide = sum(1 for op, a in ops if re.match(arith + "pd", op) and "zmm" in a)
        scalar = sum(1 for op, _ in ops if re.match(arith + "sd", op))
        counts[name] = (packed + wide, scalar)
    return counts


def _compile_costs():
    """(set-up compile wall s, its output line, first-call times in a fresh process)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        line = subprocess.run([sys.executable, str(REPO / "tools" / "warm_kernels.py")], env=env,
                              capture_output=True, text=True, check=True).stdout.strip()
        line = "; ".join(line.splitlines())
        setup = time.perf_counter() - t0
        code = FIRST_CALL.format(repo=str(REPO), mission=str(MISSION))
        first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True).stdout.split()
    return setup, line, [float(v) for v in first]


def _reconfigure(vehicle, task, settings, repeats):
    optimize(vehicle, task, vehicle.baseline_configuration,
             OptimizerSettings(population=8, generations=1, seed=1, ensemble=settings.ensemble))
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = optimize(vehicle, task, vehicle.baseline_configuration, settings)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def _search_rate(vehicle, task, populations, search_hz, flight_hz, repeats):
    """Objectives of populations at the search and the flying rate on the same K = 8 plants.

    Returns {label: (spearman rho, regret, seconds at search rate, seconds at flying rate)}:
    rho of the two rankings, and how much worse (relative J at the flying rate) the
    candidate the search rate ranks first is than the flying rate's own best.
    """
    from scipy.stats import spearmanr

    settings = OptimizerSettings(ensemble=8, seed=1)
    plants = Ensemble.draw(vehicle, 8, seed=1)
    out = {}
    for label, genomes in populations.items():
        scores, times = {}, {}
        for hz in (search_hz, flight_hz):
            at = dataclasses.replace(task, dt=1.0 / hz)
            scorer = Scorer(vehicle, at, settings, ensemble=plants)
            scorer.judge(genomes[:8], plants)  # load, outside the timing
            times[hz] = _median_time(lambda s=scorer, g=genomes: s.judge(g, plants), repeats)
            scores[hz] = scorer.judge(genomes, plants)[0]
        rho = float(spearmanr(scores[search_hz], scores[flight_hz]).statistic)
        best = scores[flight_hz].min()
        regret = float(scores[flight_hz][int(np.argmin(scores[search_hz]))] / best - 1.0)
        out[label] = (rho, regret, times[search_hz], times[flight_hz])
    return out


def main(argv=None):  # noqa: C901 - one linear report
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--numpy-steps", type=int, default=200,
                        help="steps of the numpy loops to time")
    parser.add_argument("--no-compile", action="store_true",
                        help="skip the cold compile of every kernel (about a minute)")
    parser.add_argument("--no-asm", action="store_true",
                        help="skip the instruction counts (fresh compiles, about 20 s)")
    args = parser.parse_args(argv)

    mission = load_mission(MISSION)
    vehicle = mission.vehicle
    task = mission.task("survey")
    threads = numba.config.NUMBA_NUM_THREADS
    load0 = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numba {numba.__version__} ({threads} threads), numpy {np.__version__}")
    print(f"load average at start: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} "
          f"({_idle(load0)})")
    print(f"task: {task.name}, {task.steps} steps at {1 / task.dt:g} Hz; vehicle {vehicle.name} "
          f"({vehicle.thrusters.n} thrusters); vector kernel blocks of {vkernels.BLOCK} lanes")

    rng = np.random.default_rng(1)
    lo, hi = vehicle.search.lower, vehicle.search.upper
    random = rng.uniform(lo, hi, (POPULATION, lo.size))
    late = _late_population(vehicle, task, rng)
    robust = Ensemble.draw(vehicle, 8, seed=1)
    nominal = Ensemble.nominal(vehicle.thrusters.n)
    cases = {"random genomes": (random, nominal), "late-GA genomes": (late, nominal),
             "random on K=8 ensemble": (random, robust)}
    print("\nkernels, vehicle-steps/s (Rollout.run, medians of "
          f"{args.repeats}, timed alternately)")
    rates = {}
    for label, (genomes, ensemble) in cases.items():
        r, result = _kernel_rates(vehicle, task, genomes, ensemble, args.repeats)
        rates[label] = r
        sat = float(np.mean(result.saturation))
        print(f"  {label:24s} ({result.ise.size} lanes, {sat:.0%} of steps saturated, "
              f"{int(result.truncated.sum() + result.diverged.sum())} stopped early)")
        for (kernel, t), rate in r.items():
            print(f"    {kernel:6s} kernel, {t} thread{'s' if t > 1 else ' '}: "
                  f"{rate / 1e6:6.2f} M  ({rate / r[('scalar', t)]:.2f}x the scalar kernel)")

    config = vehicle.configuration("vectored_hand")
    k = args.numpy_steps
    np_rate = k / _median_time(lambda: numpy_loop(vehicle, task, config, k),
                               max(1, args.repeats // 2))
    ref_rate = k / _median_time(lambda: reference_rollout(vehicle, task, config, steps=k), 1)
    print(f"\nplain numpy per-vehicle loop (numpy_loop): {np_rate:,.0f} vehicle-steps/s")
    print(f"reference_rollout (the tests' slow oracle): {ref_rate:,.0f} vehicle-steps/s")

    tick_ns = _tick_ns()
    print(f"\nvector kernel stage profile, 1 thread, ns per lane-step (cycle counter, "
          f"{1 / tick_ns:.2f} GHz ticks)")
    for label, (genomes, ensemble) in cases.items():
        stages, outside, busy = _profile(vehicle, task, genomes, ensemble, tick_ns,
                                         args.repeats)
        total = sum(stages.values())
        parts = ", ".join(f"{name} {ns:.1f}" for name, ns in stages.items())
        print(f"  {label:24s} {parts}; total {total:.1f} ns = {1e3 / total:.2f} M steps/s")
        print(f"  {'':24s} lane-steps outside the bounds {outside:.0%}; active-set lanes "
              f"busy {busy:.0%} of the iterations run")

    if not args.no_asm:
        print("\nvectorisation: packed / scalar double arithmetic instructions per stage "
              "(fresh compiles)")
        for n in sorted({vehicle.thrusters.n, 8}):
            counts = _asm_counts(n)
            print(f"  {n} thrusters: " + ", ".join(f"{name.strip('_')} {p}/{s}"
                                                    for name, (p, s) in counts.items()))

    repeats = max(1, args.repeats // 2)
    settings = OptimizerSettings(population=POPULATION, generations=40, seed=1)
    reconf, result = _reconfigure(vehicle, task, settings, repeats)
    robust_s, robust_result = _reconfigure(
        vehicle, task, OptimizerSettings(population=POPULATION, generations=40, seed=1,
                                         ensemble=8), repeats)
    print(f"\ndefault reconfiguration (64 x 40 generations, {result.evaluations} evaluations): "
          f"{reconf:.3f} s; best rms {result.best_fitness.rms:.4f} m vs fixed "
          f"{result.current_fitness.rms:.3f} m")
    print(f"robust reconfiguration (the same on K = 8 plants with sensor noise, "
          f"{robust_result.evaluations * 8} lane evaluations): {robust_s:.3f} s; best worst-case "
          f"rms {robust_result.best_ensemble.worst_rms:.4f} m")

    search_hz, flight_hz = mission.search_rate_hz, 50.0
    rate = _search_rate(vehicle, task, {"random genomes": random, "late-GA genomes": late},
                        search_hz, flight_hz, repeats)
    print(f"\nsearch rate {search_hz:g} Hz against the flying rate {flight_hz:g} Hz (robust "
          "objective, the same K = 8 plants, 64 candidates):")
    for label, (rho, regret, t_s, t_f) in rate.items():
        print(f"  {label:24s} Spearman rho {rho:.3f}; the {search_hz:g} Hz first is "
              f"{100 * regret:.1f} % above the {flight_hz:g} Hz best; {t_s:.3f} s vs "
              f"{t_f:.3f} s: {t_f / t_s:.2f}x faster")
    speedup = rate["late-GA genomes"][3] / rate["late-GA genomes"][2]
    spearman = rate["late-GA genomes"][0]

    if not args.no_compile:
        setup, line, first = _compile_costs()
        print(f"\nset-up compile of every kernel into an empty cache (tools/warm_kernels.py): "
              f"{setup:.1f} s wall  [{line}]")
        print(f"fresh process, warm cache: import + load {first[0]:.2f} s, first vector call "
              f"{first[1]:.2f} s, a later call {first[2] * 1e3:.1f} ms")

    load1 = os.getloadavg()
    print(f"\nload average at the end: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} "
          f"({_idle(load1)}; the 1-minute figure includes this benchmark's own threads)")
    r = rates["random genomes"]
    fastest = max(r[("vector", threads)], r[("scalar", threads)])
    print(f"BENCH steps_per_s={fastest:.0f} scalar_steps_per_s={r[('scalar', threads)]:.0f} "
          f"numpy_loop_steps_per_s={np_rate:.0f} ratio={fastest / np_rate:.1f} "
          f"reconfigure_s={reconf:.3f} robust_reconfigure_s={robust_s:.3f} "
          f"search_rate_speedup={speedup:.2f} search_rate_spearman={spearman:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
