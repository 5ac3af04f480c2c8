"""Fast tier: the rollout's optional servo slews and per-plant thrust lag (the stress set's axes).

What is tested and why
----------------------
* Off by default, bit for bit: with no initial angles, or initial angles equal to
  the configuration's, and with a truth whose lag and servo factors are 1, both
  kernels return exactly what they return without them (the searches never slew).
* A truth plant's thrust lag (``Perturbation.time_constant``) and servo rate
  (``servo_rate``), and a slew from other initial angles (``angles0``), give the
  same numbers in the scalar kernel, the vectorised kernel and the numpy oracle
  (``rollout.reference_rollout``: the servo law and the matrices rebuilt from
  each step's angles written out in numpy), and the same as the in-process node
  chain (``plant.NodeChain``: the simulator's servos, the allocator rebuilding
  from the measured angles), which does not snap an arrived angle to its target.
* What they do: a longer thrust lag and a slower servo track worse; a stuck
  thruster does not slew; ``kernels.servo_step`` moves at most ω_max dt per step
  and snaps an angle that has arrived.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from auv_reconfig.core import kernels
from auv_reconfig.core.faults import ThrusterFault, ThrusterHealth
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plant import NodeChain
from auv_reconfig.core.rollout import Rollout, initial_state, reference_rollout
from auv_reconfig.core.uncertainty import Ensemble, Perturbation

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / "config" / "missions" / "tidal_turbine.yaml"
HEAVY = REPO / "config" / "vehicles" / "bluerov2_heavy.yaml"
ORACLE = 1e-8  # relative: compiled kernels against the numpy model (round-off only)
CHAIN = 1e-6  # relative: against the node chain (its angles approach without snapping)
THRUST = 1e-5  # relative: final thrusts and integral state against the numpy model (below)


@pytest.fixture(scope="module")
def mission():
    return load_mission(MISSION)


@pytest.fixture(scope="module")
def heavy():
    return load_mission(MISSION, vehicle_path=HEAVY)


def _short(task, seconds):
    return dataclasses.replace(task, duration=seconds)


def _angles(config):
    return np.r_[config.azimuth, config.elevation]


def _assert_same(a, b):
    for name in ("ise", "energy", "saturation", "diverged", "truncated", "steps_done", "final",
                 "rms_origin", "rms_bow", "max_roll", "max_pitch", "max_error"):
        assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _plants(n):
    """A nominal plant and three with other lags and servo rates (and other factors)."""
    return [Perturbation.nominal(n),
            Perturbation.from_factors(n, added_mass=1.1, time_constant=2.0, servo_rate=0.25),
            Perturbation.from_factors(n, linear_damping=0.8, time_constant=0.5, servo_rate=0.5,
                                      current_error=[0.05, -0.05, 0.0]),
            Perturbation.from_factors(n, thrust=0.95, servo_rate=2.0)]


@pytest.mark.parametrize("kernel", ["scalar", "vector"])
def test_no_slew_and_unit_factors_change_nothing_bitwise(mission, kernel):
    v = mission.vehicle
    n = v.thrusters.n
    task = _short(mission.task("survey"), 6.0)
    rng = np.random.default_rng(3)
    x = np.vstack([rng.uniform(v.search.lower, v.search.upper, (10, v.search.lower.size)),
                   [c.to_vector() for c in v.configurations.values()]])
    r = Rollout(v, task, kernel=kernel)
    plain = r.run(x)
    same_angles = r.run(x, angles0=x[:, :2 * n])
    unit = Perturbation.from_factors(n, time_constant=1.0, servo_rate=1.0)
    assert unit.is_nominal
    _assert_same(plain, same_angles)
    _assert_same(plain, r.run(x, ensemble=Ensemble.of([unit])))
    ens = Ensemble.draw(v, 3, seed=5)
    _assert_same(r.run(x, ensemble=ens), r.run(x, ensemble=ens, angles0=x[:, :2 * n]))


@pytest.mark.parametrize("case", ["rsm_survey", "rsm_hover", "heavy_transit"])
def test_lag_and_slew_agree_in_both_kernels_and_the_numpy_oracle(mission, heavy, case):
    m, task_name, cfg, start = {
        "rsm_survey": (mission, "survey", "vectored_hand", "rsm_fixed"),
        "rsm_hover": (mission, "hub_hover", "rsm_fixed", "vectored_hand"),
        "heavy_transit": (heavy, "transit", "heavy", None),
    }[case]
    v = m.vehicle
    n = v.thrusters.n
    task = _short(m.task(task_name), 8.0)
    config = v.configuration(cfg)
    a0 = (_angles(v.configuration(start)) if start else
          _angles(config) + np.deg2rad(np.linspace(-40.0, 40.0, 2 * n)))
    plants = _plants(n)
    ens = Ensemble.of(plants)
    results = {k: Rollout(v, task, kernel=k).run([config, config], ensemble=ens, angles0=a0)
               for k in ("scalar", "vector")}
    still = Rollout(v, task, kernel="scalar").run([config], ensemble=ens)
    for k, p in enumerate(plants):
        ise, energy, final = reference_rollout(v, task, config, perturbation=p, angles0=a0)
        for name, r in results.items():
            assert r.steps_done[k] == task.steps, name
            assert r.ise[k] == pytest.approx(ise, rel=ORACLE), (name, k)
            assert r.energy[k] == pytest.approx(energy, rel=ORACLE), (name, k)
            assert_allclose(r.final[k, :12], final[:12], rtol=0,
                            atol=ORACLE * np.abs(final[:12]).max(), err_msg=f"{name} plant {k}")
            # While slewing the oracle solves for Pm by LU, the kernels by Cholesky, and the
            # Heavy's H (eight thrusters, six DOF) has a condition number of ~4e9: thrusts
            # that B maps to nothing differ at round-off times that, the wrench does not.
            assert_allclose(r.final[k, 12:], final[12:], rtol=0,
                            atol=THRUST * np.abs(final[12:]).max(), err_msg=f"{name} plant {k}")
        assert results["scalar"].ise[k] != still.ise[k]  # the slew is flown
    # Lanes of one candidate on one plant agree whichever lane they are.
    assert_array_equal(results["vector"].ise[:4], results["vector"].ise[4:])


def test_slew_matches_the_node_chain_with_the_simulators_servos(mission):
    v = mission.vehicle
    task = _short(mission.task("survey"), 10.0)
    config = v.configuration("vectored_hand")
    start = v.configuration("rsm_fixed")
    for p in _plants(v.thrusters.n)[:3]:
        x0 = initial_state(task, config.tracking_point)
        chain = NodeChain(v, task, dataclasses.replace(config, azimuth=start.azimuth,
                                                       elevation=start.elevation),
                          x0, perturbation=p)
        chain.apply(config)
        ref_p, ref_v, ref_a = task.reference()
        for k in range(task.steps):
            chain.step(ref_p[k], ref_v[k], ref_a[k])
        r = Rollout(v, task).run([config], ensemble=Ensemble.of([p]), angles0=_angles(start))
        assert r.ise[0] == pytest.approx(chain.metrics.ise, rel=CHAIN)
        assert r.energy[0] == pytest.approx(chain.metrics.energy, rel=CHAIN)
        assert_allclose(r.final[0, :12], chain.plant.x[:12], rtol=0, atol=CHAIN)


def test_a_longer_lag_and_a_slower_servo_track_worse(mission):
    v = mission.vehicle
    n = v.thrusters.n
    task = _short(mission.task("survey"), 20.0)
    config = v.configuration("vectored_hand")
    r = Rollout(v, task)
    lags = r.run([config], ensemble=Ensemble.of(
        [Perturbation.from_factors(n, time_constant=f) for f in (0.5, 1.0, 4.0)]))
    assert lags.ise[0] < lags.ise[1] < lags.ise[2]
    rates = r.run([config], angles0=_angles(v.configuration("rsm_fixed")), ensemble=Ensemble.of(
        [Perturbation.from_factors(n, servo_rate=f) for f in (4.0, 1.0, 0.1)]))
    still = r.run([config])
    assert still.ise[0] < rates.ise[0] < rates.ise[1] < rates.ise[2]


def test_a_stuck_thruster_does_not_slew(mission):
    v = mission.vehicle
    task = _short(mission.task("survey"), 6.0)
    config = v.configuration("vectored_hand")
    health = ThrusterHealth.healthy(4).with_fault(0, ThrusterFault("stern_port", "stuck"),
                                                  0.2, 0.1)
    a0 = _angles(config)
    moved = a0.copy()
    moved[[0, 4]] += 0.5  # only the stuck thruster's angles differ
    for kernel in ("scalar", "vector"):
        r = Rollout(v, task, kernel=kernel)
        _assert_same(r.run([config], health=health, angles0=a0),
                     r.run([config], health=health, angles0=moved))


def test_servo_step_is_rate_limited_and_snaps_on_arrival():
    angles = np.array([0.0, 1.0, -0.5])
    target = np.array([1.0, 1.0 + 1e-10, -0.5 - 0.01])
    gain, limit = 0.2, 0.05
    before = angles.copy()
    assert not kernels.servo_step(angles, target, gain, limit, 3)
    assert_allclose(angles - before, [limit, 2e-11, -0.002], rtol=1e-6)
    for _ in range(400):
        if kernels.servo_step(angles, target, gain, limit, 3):
            break
    assert_array_equal(angles, target)
