"""Fast-tier tests of the population-vectorised rollout (``core.vkernels``).

What is tested and why
----------------------
* Same results as the scalar kernel (``kernels.rollout_batch``, itself checked
  against the numpy oracle in test_core_rollout): both vehicles (4 and 8
  thrusters, i.e. both compiled specialisations), the transit, survey and
  station-keeping tasks of the tidal-turbine mission cut to a few seconds,
  random genomes from the search bounds (most of them saturate) plus the
  vehicles' own configurations (which track), on the nominal plant and on
  perturbed ensembles with sensor noise, with thruster faults (weak, dead,
  stuck servos) the allocator does or does not know about, with initial
  thrust and integral state (the integral action must have moved), and with
  the ISE limit stopping lanes. A command exactly at its bound is saturated
  in both kernels (the integral action frozen).

  Lanes that never saturate must agree to 1e-9 relative in every metric and
  in the final state (measured ~1e-14: the same arithmetic up to
  reassociation and a sin/cos within 2⁻⁵² of libm's). On lanes that saturate,
  round-off can pick a different active-set path and grows along unstable,
  saturated trajectories (a calibration prototype saw up to 10 % ISE on
  metre-error candidates over a whole task), so there the test asks for what
  the optimiser uses: the same status (completed / diverged / truncated) and
  number of steps done, and the optimiser's lane objective J within 2 %
  (measured here: ≤ 1e-12 relative on these short tasks).
* Candidates that blow up (absurd gains) or are not numbers (a NaN genome) are
  reported diverged and never crash nor disturb the other lanes of their block.
* Determinism and batch independence, bitwise: the same numbers on 1 and 2
  numba threads, for any permutation of the batch and for any subset of it
  (which changes the blocks and the padding lanes around each lane).
* ``kernel="auto"`` (Rollout's and the optimiser's default) is the vectorised
  kernel; a trace, which only the scalar kernel writes, falls back to it, and
  so does auto when ``vkernels`` cannot be imported.
* The branch-free sin/cos and angle wrap against the library functions.

A slow test checks that the stages' lane loops compile to packed (SIMD)
instructions. No ROS is imported.
"""

import math
import re
import sys
from dataclasses import replace
from pathlib import Path

import numba
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from auv_reconfig.core import kernels, vkernels
from auv_reconfig.core.faults import ThrusterFault, ThrusterHealth
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import lane_objectives
from auv_reconfig.core.rollout import Rollout, initial_state
from auv_reconfig.core.settings import OptimizerSettings
from auv_reconfig.core.uncertainty import Ensemble

REPO_ROOT = Path(__file__).resolve().parent.parent
MISSION = REPO_ROOT / "config" / "missions" / "tidal_turbine.yaml"
HEAVY = REPO_ROOT / "config" / "vehicles" / "bluerov2_heavy.yaml"
TASK_NAMES = ("transit", "survey", "hub_hover")
SECONDS = 6.0  # task length of the comparisons
TIGHT = 1e-9  # relative, lanes that never saturate
LOOSE = 0.02  # relative, lane objective J of lanes that saturate


@pytest.fixture(scope="module")
def missions():
    """The tidal-turbine mission with its RSM (4 thrusters) and with the Heavy (8)."""
    return {"rsm": load_mission(MISSION), "heavy": load_mission(MISSION, vehicle_path=HEAVY)}


def _short(task, seconds=SECONDS):
    return replace(task, duration=seconds)


def _population(vehicle, count, seed):
    """Random genomes within the search bounds, then the vehicle's own configurations."""
    rng = np.random.default_rng(seed)
    lo, hi = vehicle.search.lower, vehicle.search.upper
    own = [vehicle.configuration(name).to_vector() for name in vehicle.configurations]
    return np.vstack([rng.uniform(lo, hi, (count, lo.size))] + own)


def _stiff(vehicle, genomes):
    """``genomes`` with stiff gains and an off-centre tracking point: they saturate."""
    n = vehicle.thrusters.n
    x = genomes.copy()
    x[:, 2 * n:2 * n + 12] = 3.0
    x[:, 2 * n + 18:2 * n + 21] = [0.1, -0.05, 0.05]
    return x


def _both(vehicle, task, genomes, **kwargs):
    """(vector, scalar) BatchResults of the same call."""
    return tuple(Rollout(vehicle, task, kernel=k).run(genomes, **kwargs)
                 for k in ("vector", "scalar"))


def _assert_agree(vec, sca, steps):
    """The module docstring's agreement; returns (tight lanes, saturating lanes) checked."""
    assert_array_equal(vec.diverged, sca.diverged)
    assert_array_equal(vec.truncated, sca.truncated)
    assert_array_equal(vec.steps_done, sca.steps_done)
    tight = (sca.saturation == 0) & (vec.saturation == 0) & ~sca.diverged
    for name in ("ise", "energy", "rms_origin", "rms_bow", "max_roll", "max_pitch", "max_error"):
        assert_allclose(getattr(vec, name)[tight], getattr(sca, name)[tight], rtol=TIGHT,
                        atol=0, err_msg=name)
    scale = np.abs(sca.final[tight]).max(initial=1.0)
    assert_allclose(vec.final[tight], sca.final[tight], rtol=TIGHT, atol=TIGHT * scale)
    saturating = ~tight & ~sca.diverged
    settings = OptimizerSettings()
    j_vec = lane_objectives(vec, steps, settings)[2][saturating]
    j_sca = lane_objectives(sca, steps, settings)[2][saturating]
    assert_allclose(j_vec, j_sca, rtol=LOOSE)
    assert_allclose(vec.saturation[saturating], sca.saturation[saturating], atol=LOOSE)
    return int(tight.sum()), int(saturating.sum())


def _assert_same(a, b):
    """Bitwise equal BatchResults."""
    for name in ("ise", "energy", "saturation", "diverged", "truncated", "steps_done", "final",
                 "rms_origin", "rms_bow", "max_roll", "max_pitch", "max_error"):
        assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("task_name", TASK_NAMES)
@pytest.mark.parametrize("vehicle_name", ["rsm", "heavy"])
def test_matches_scalar_kernel_on_the_nominal_plant(missions, vehicle_name, task_name):
    """Random and hand-made candidates, then stiff ones 3 m off: both allocation branches run."""
    mission = missions[vehicle_name]
    vehicle = mission.vehicle
    task = _short(mission.task(task_name))
    base = _population(vehicle, 20, seed=11)
    vec, sca = _both(vehicle, task, base)
    tight, saturating = _assert_agree(vec, sca, task.steps)
    x0 = initial_state(task, np.zeros(3)) + np.r_[3.0, -2.0, 1.0, 0.0, 0.0, 0.8, np.zeros(6)]
    vec, sca = _both(vehicle, task, _stiff(vehicle, base[-6:]), x0=x0)
    more = _assert_agree(vec, sca, task.steps)
    assert tight >= 2 and saturating + more[1] >= 2


@pytest.mark.parametrize("vehicle_name", ["rsm", "heavy"])
def test_matches_scalar_kernel_on_perturbed_noisy_ensembles(missions, vehicle_name):
    """K = 3 truth plants drawn from the vehicle's uncertainty, with sensor noise."""
    mission = missions[vehicle_name]
    vehicle = mission.vehicle
    task = _short(mission.task("survey"))
    ensemble = Ensemble.draw(vehicle, 3, seed=4)
    assert ensemble.noise.any
    genomes = _population(vehicle, 12, seed=12)
    vec, sca = _both(vehicle, task, genomes, ensemble=ensemble)
    assert vec.ise.size == 3 * genomes.shape[0]
    tight, saturating = _assert_agree(vec, sca, task.steps)
    assert tight >= 2 and tight + saturating >= 20


@pytest.mark.parametrize("vehicle_name", ["rsm", "heavy"])
def test_matches_scalar_kernel_with_a_fault_the_allocator_does_not_know(missions,
                                                                          vehicle_name):
    """A weak thruster and a stuck servo in the truth; the allocator believes all healthy."""
    mission = missions[vehicle_name]
    vehicle = mission.vehicle
    n = vehicle.thrusters.n
    names = vehicle.thrusters.names
    task = _short(mission.task("transit"))
    health = ThrusterHealth.healthy(n).with_fault(
        0, ThrusterFault(names[0], "efficiency", efficiency=0.4), 0.0, 0.0).with_fault(
        1, ThrusterFault(names[1], "stuck_at", azimuth=0.3, elevation=-0.2), 0.0, 0.0)
    genomes = _population(vehicle, 12, seed=13)
    for known in (ThrusterHealth.healthy(n), health):
        vec, sca = _both(vehicle, task, genomes, health=health, known_health=known)
        tight, saturating = _assert_agree(vec, sca, task.steps)
        assert tight + saturating >= 8
    # A dead thruster and a servo stuck where it was, both known (after detection).
    dead = ThrusterHealth.healthy(n).with_fault(
        n - 1, ThrusterFault(names[n - 1], "dead", efficiency=0.0), 0.0, 0.0).with_fault(
        0, ThrusterFault(names[0], "stuck"), 0.5, 0.1)
    vec, sca = _both(vehicle, task, genomes, health=dead)
    assert (vec.final[:, 12 + n - 1] == 0.0).all()  # no thrust from the dead one
    tight, saturating = _assert_agree(vec, sca, task.steps)
    assert tight + saturating >= 8


def test_a_command_at_its_bound_is_saturated_as_in_the_scalar_kernel(missions):
    """A known-dead thruster whose lower bound is 0: its command sits at the bound each step.

    ``kernels.allocate`` counts a command at its bound as saturated (the controller node
    reads saturation off the commands), so every step saturates and the integral action
    stays frozen at w0; the vectorised allocation must say the same.
    """
    mission = missions["rsm"]
    vehicle = mission.vehicle
    n = vehicle.thrusters.n
    task = _short(mission.task("survey"), 2.0)
    health = ThrusterHealth.healthy(n).with_fault(
        0, ThrusterFault(vehicle.thrusters.names[0], "dead", efficiency=0.0), 0.0, 0.0)
    genomes = _population(vehicle, 4, seed=20)
    w0 = np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.005])
    results = []
    for kernel in ("vector", "scalar"):
        rollout = Rollout(vehicle, task, kernel=kernel)
        u_min = rollout.ctrl.u_min.copy()
        u_min[0] = 0.0
        rollout.ctrl = rollout.ctrl._replace(u_min=u_min)
        results.append(rollout.run(genomes, health=health, w0=w0))
    vec, sca = results
    assert (sca.saturation == 1.0).all()
    assert_array_equal(vec.saturation, sca.saturation)
    for r in (vec, sca):
        assert_array_equal(r.final[:, 12 + n:], np.broadcast_to(w0, (genomes.shape[0], 6)))
    _assert_agree(vec, sca, task.steps)


@pytest.mark.parametrize("vehicle_name", ["rsm", "heavy"])
def test_matches_scalar_kernel_from_a_given_state_thrust_and_integral(missions, vehicle_name):
    """x0 off the reference, thrust0 and w0 given (the optimiser's mid-mission starts)."""
    mission = missions[vehicle_name]
    vehicle = mission.vehicle
    n = vehicle.thrusters.n
    task = _short(mission.task("hub_hover"))
    genomes = _population(vehicle, 12, seed=14)
    x0 = initial_state(task, np.zeros(3)) + np.r_[0.3, -0.2, 0.1, 0.0, 0.0, 0.2, np.zeros(6)]
    thrust0 = np.linspace(-5.0, 8.0, n)
    w0 = np.array([0.05, -0.02, 0.01, 0.0, 0.0, 0.03])
    vec, sca = _both(vehicle, task, genomes, x0=x0, thrust0=thrust0, w0=w0)
    tight, _ = _assert_agree(vec, sca, task.steps)
    # The integral action ran on lanes compared to 1e-9: their w moved away from w0.
    unsaturated = (sca.saturation == 0) & ~sca.diverged
    assert tight >= 1
    assert (np.abs(sca.final[unsaturated, 12 + n:] - w0).max(axis=1) > 1e-6).any()
    # thrust0 really is the start: with it the first step's energy differs from starting at
    # the first command (NaN thrust0).
    later = Rollout(vehicle, task, kernel="vector").run(genomes, x0=x0, w0=w0)
    assert not np.allclose(later.energy, vec.energy)


def test_ise_limit_stops_the_same_lanes_at_the_same_step(missions):
    """A limit between the best and worst lanes' ISE truncates some, like the scalar kernel."""
    mission = missions["rsm"]
    vehicle = mission.vehicle
    task = _short(mission.task("survey"), 10.0)
    genomes = _population(vehicle, 30, seed=15)
    free = Rollout(vehicle, task, kernel="scalar").run(genomes)
    limit = float(np.median(free.ise))
    vec, sca = _both(vehicle, task, genomes, ise_limit=limit)
    assert 5 <= sca.truncated.sum() <= genomes.shape[0] - 5
    _assert_agree(vec, sca, task.steps)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_divergent_and_nan_candidates_are_diverged_and_do_not_disturb_their_block(missions):
    """Gains that overflow (1e300), a NaN genome, a start 150 m off: diverged, no crash."""
    mission = missions["rsm"]
    vehicle = mission.vehicle
    n = vehicle.thrusters.n
    task = _short(mission.task("transit"))
    good = _population(vehicle, 5, seed=16)
    absurd = good[0].copy()
    absurd[2 * n:2 * n + 12] = 1e300
    nan = good[1].copy()
    nan[0] = np.nan
    genomes = np.vstack([good[:3], absurd, nan, good[3:]])
    vec, sca = _both(vehicle, task, genomes)
    assert vec.diverged[3] and vec.diverged[4]
    assert vec.steps_done[3] <= 2 and vec.steps_done[4] == 1
    _assert_agree(vec, sca, task.steps)
    alone = Rollout(vehicle, task, kernel="vector").run(np.vstack([good[:3], good[3:]]))
    for name in ("ise", "energy", "final"):
        assert_array_equal(np.delete(getattr(vec, name), [3, 4], axis=0), getattr(alone, name))
    # 150 m off the reference: past the divergence error at once, for every lane.
    far = initial_state(task, np.zeros(3)) + np.r_[150.0, np.zeros(11)]
    vec, sca = _both(vehicle, task, good, x0=far)
    assert vec.diverged.all() and (vec.steps_done == 1).all()
    _assert_agree(vec, sca, task.steps)


def _mixed_batch(missions):
    mission = missions["rsm"]
    vehicle = mission.vehicle
    base = _population(vehicle, 17, seed=17)
    genomes = np.vstack([base, _stiff(vehicle, base[:3])])
    genomes[5, 2 * vehicle.thrusters.n:2 * vehicle.thrusters.n + 12] = 1e300  # diverges
    return vehicle, _short(mission.task("survey")), genomes


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_bitwise_deterministic_across_thread_counts(missions):
    """1 and 2 numba threads, several blocks, mixed saturating / diverging lanes."""
    vehicle, task, genomes = _mixed_batch(missions)
    assert genomes.shape[0] > 2 * vkernels.BLOCK
    ensemble = Ensemble.draw(vehicle, 2, seed=6)
    one = Rollout(vehicle, task, parallel=False, kernel="vector").run(genomes, ensemble=ensemble)
    threads = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        two = Rollout(vehicle, task, parallel=True, kernel="vector").run(genomes,
                                                                         ensemble=ensemble)
    finally:
        numba.set_num_threads(threads)
    _assert_same(one, two)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_lane_does_not_depend_on_its_neighbours_or_padding(missions):
    """Permuted batches and subsets (other blocks, other padding lanes): bitwise the same."""
    vehicle, task, genomes = _mixed_batch(missions)
    full = Rollout(vehicle, task, kernel="vector").run(genomes)
    order = np.random.default_rng(18).permutation(genomes.shape[0])
    permuted = Rollout(vehicle, task, kernel="vector").run(genomes[order])
    for name in ("ise", "energy", "steps_done", "final", "max_error"):
        assert_array_equal(getattr(permuted, name), getattr(full, name)[order], err_msg=name)
    for subset in ([0], [5], [2, 19, 7], list(range(3, 14))):
        part = Rollout(vehicle, task, kernel="vector").run(genomes[subset])
        for name in ("ise", "energy", "steps_done", "final", "max_error"):
            assert_array_equal(getattr(part, name), getattr(full, name)[subset], err_msg=name)


def test_auto_is_the_vectorised_kernel_and_a_trace_falls_back_to_the_scalar(missions,
                                                                            monkeypatch):
    """Rollout's and the optimiser's default kernel; the trace only the scalar one writes.

    Without ``vkernels`` (it failed to import) auto is the scalar kernel.
    """
    import auv_reconfig.core as core
    from auv_reconfig.core.optimizer import Scorer

    mission = missions["rsm"]
    vehicle = mission.vehicle
    task = _short(mission.task("survey"), 2.0)
    genomes = _population(vehicle, 9, seed=21)
    auto = Rollout(vehicle, task)
    assert auto.kernel == "vector"
    assert Scorer(vehicle, task, OptimizerSettings()).rollout.kernel == "vector"
    _assert_same(auto.run(genomes), Rollout(vehicle, task, kernel="vector").run(genomes))
    # A trace (log_index >= 0) is written by the scalar kernel only: auto gives its trace.
    c = genomes.shape[0] - 1  # one of the vehicle's own configurations: it flies the task
    trace = auto.run(genomes, log_index=c)
    want = Rollout(vehicle, task, kernel="scalar").run(genomes, log_index=c)
    _assert_same(trace.result, want.result)
    assert trace.t.size == want.t.size == task.steps
    for name in ("eta", "nu", "thrust", "command", "tau_d", "saturated"):
        assert_array_equal(getattr(trace, name), getattr(want, name), err_msg=name)
    monkeypatch.delattr(core, "vkernels")
    monkeypatch.setitem(sys.modules, "auv_reconfig.core.vkernels", None)
    assert Rollout(vehicle, task).kernel == "scalar"


def test_empty_batch_is_a_no_op(missions):
    vehicle = missions["rsm"].vehicle
    rollout = Rollout(vehicle, _short(missions["rsm"].task("survey")), kernel="vector")
    lanes = kernels.LaneParams(*(np.zeros((0,) + a.shape[1:], dtype=a.dtype) for a in
                                 _lanes_of(rollout, vehicle)))
    out, final = np.zeros((0, kernels.OUT_FIELDS)), np.zeros((0, 12 + vehicle.thrusters.n + 6))
    vkernels.rollout_lanes(rollout.ref, rollout.nominal, rollout.ctrl,
                           rollout.truth(Ensemble.nominal(vehicle.thrusters.n)), lanes, np.inf,
                           out, final)


def _lanes_of(rollout, vehicle):
    from auv_reconfig.core.rollout import lane_params

    n = vehicle.thrusters.n
    x = vehicle.baseline_configuration.to_vector()[None]
    h = ThrusterHealth.healthy(n)
    return lane_params(vehicle, x, Ensemble.nominal(n), h, h,
                       initial_state(rollout.task, x[:, 2 * n + 18:]))


def test_sincos_is_within_one_ulp_of_one_of_libm():
    rng = np.random.default_rng(19)
    xs = np.r_[rng.uniform(-1.0, 1.0, 2000), rng.uniform(-60.0, 60.0, 2000),
               np.arange(-40, 41) * (math.pi / 4), 0.0, -0.0, 1e-300, 3.0e5]
    for x in xs:
        s, c = vkernels._sincos(x)
        assert abs(s - math.sin(x)) <= 2.0 ** -52
        assert abs(c - math.cos(x)) <= 2.0 ** -52
    s, c = vkernels._sincos(np.nan)
    assert math.isnan(s) and math.isnan(c)


def test_wrap_matches_the_scalar_kernel():
    xs = np.r_[np.linspace(-40.0, 40.0, 4001), np.arange(-12, 13) * math.pi, 1e-17, -1e-17]
    for x in xs:
        assert vkernels._wrap(x) == pytest.approx(kernels.wrap(x), abs=4e-15)
        assert -math.pi <= vkernels._wrap(x) < math.pi


def _packed_counts(function):
    """(packed, scalar) double-precision arithmetic instructions of a fresh compile."""
    asm = next(iter(function.inspect_asm().values())).split("_ZN7cpython")[0]
    ops = re.findall(r"^\s+(v\w+)\s+([^\n]*)", asm, re.M)
    arith = r"v(fn?m(add|sub)\d+|add|sub|mul|div|sqrt|max|min|cmp)"
    packed = sum(1 for op, args in ops if re.match(arith + "pd", op) and "mm" in args
                 and "xmm" not in args)
    scalar = sum(1 for op, _ in ops if re.match(arith + "sd", op))
    return packed, scalar


@pytest.mark.slow
def test_every_stage_compiles_to_packed_instructions(missions):
    """Fresh compiles of each stage (4 thrusters): packed ymm arithmetic, next to no scalar."""
    vehicle = missions["rsm"].vehicle
    nt = (0,) * vehicle.thrusters.n
    scratch = np.zeros(vkernels._nrows.py_func(len(nt))[-1])
    stages = {"_sense": (scratch,), "_command": (scratch,), "_allocate": (scratch, nt),
              "_account": (scratch, nt, False), "_thrust_wrenches": (scratch, nt),
              "_rk_first": (scratch,), "_rk_mid": (scratch, 0.5), "_rk_last": (scratch,),
              "_lag_and_check": (scratch, nt)}
    for name, args in stages.items():
        fresh = numba.njit(**dict(vkernels.JIT, cache=False))(getattr(vkernels, name).py_func)
        fresh.compile(tuple(numba.typeof(a) for a in args))
        packed, scalar = _packed_counts(fresh)
        assert packed >= 8 and scalar <= 0.05 * packed, (name, packed, scalar)
