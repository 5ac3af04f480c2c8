"""Fast tier: truth vs nominal, the exact thrust lag, integral action, robust scoring.

What is tested and why
----------------------
* Truth and nominal: the plant runs the perturbed truth while the controller
  keeps the nominal model; the compiled rollout equals the numpy oracle on a
  perturbed plant with sensor noise and a weak thruster, a nominal
  "perturbation" changes nothing, and a perturbation does change the result.
* The thrust lag is integrated exactly: at dt/τ = 5 (where an explicit RK4 on
  the thrust diverges) the thrust follows its closed form and the loop stays
  stable and tracks.
* Integral action: with a wrong current estimate the PD law keeps a steady
  offset; with K_i it is removed; on saturated steps the integral is frozen, and
  it never exceeds the vehicle's integral limit.
* Ensembles: draws are reproducible from their seed, a Latin hypercube spans
  each factor's whole range, corners are every ±combination, and the robust
  optimisation is deterministic across thread counts with K > 1.
"""

import dataclasses
import math
from pathlib import Path

import numba
import numpy as np
import pytest
from numpy.testing import assert_allclose

from auv_reconfig.core import kernels
from auv_reconfig.core.faults import ThrusterFault, ThrusterHealth
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import OptimizerSettings, optimize
from auv_reconfig.core.plant import ControlLaw
from auv_reconfig.core.rollout import Rollout, reference_rollout, simulate
from auv_reconfig.core.uncertainty import Ensemble, Perturbation, corners, parse_perturbation

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / 'config' / 'missions' / 'tidal_turbine.yaml'


@pytest.fixture(scope='module')
def mission():
    return load_mission(MISSION)


def _short(task, seconds):
    return dataclasses.replace(task, duration=seconds)


def test_perturbed_plant_matches_the_numpy_oracle(mission):
    """Compiled rollout = numpy model on a perturbed truth, a weak thruster and noisy sensors."""
    v = mission.vehicle
    task = _short(mission.task('survey'), 8.0)
    cfg = v.configuration('vectored_hand')
    truth = Perturbation.from_factors(v.thrusters.n, added_mass=1.2, linear_damping=0.8,
                                      quadratic_damping=1.2, mass=1.05,
                                      thrust=[0.95, 1.05, 1.0, 0.9],
                                      current_error=[0.1, -0.05, 0.0], noise_seed=3)
    ens = Ensemble.of([truth], v.uncertainty.sensor_noise)
    health = ThrusterHealth.healthy(4).with_fault(2, ThrusterFault('bow_vertical', 'efficiency',
                                                                   efficiency=0.6), 0.0, 0.0)
    r = Rollout(v, task, kernel='scalar').run([cfg], ensemble=ens, health=health)
    noise = ens.truth(v, task).noise[0]
    ise, energy, final = reference_rollout(v, task, cfg, perturbation=truth, health=health,
                                           noise=noise)
    assert r.ise[0] == pytest.approx(ise, rel=1e-9)
    assert r.energy[0] == pytest.approx(energy, rel=1e-9)
    assert_allclose(r.final[0], final, rtol=1e-8, atol=1e-10)


def test_nominal_truth_is_the_nominal_model_and_a_perturbation_matters(mission):
    v = mission.vehicle
    task = _short(mission.task('transit'), 20.0)
    cfg = v.configuration('vectored_hand')
    rollout = Rollout(v, task, kernel='scalar')
    base = rollout.run([cfg])
    same = rollout.run([cfg], ensemble=Ensemble.of([Perturbation.nominal(4)]))
    assert base.ise[0] == same.ise[0] and base.energy[0] == same.energy[0]
    other = rollout.run([cfg], ensemble=Ensemble.of([Perturbation.from_factors(
        4, added_mass=1.2, quadratic_damping=1.2, current_error=[0.1, 0.1, 0.0])]))
    assert other.ise[0] > 1.5 * base.ise[0]


def test_thrust_lag_is_exact_and_stable_at_five_time_constants_per_step(mission):
    """dt/τ = 5: thrust = a + (T0 − a) e^{−dt/τ} exactly, and the closed loop still tracks."""
    thrust = np.array([0.0, 10.0, -5.0, 30.0])
    u = np.array([20.0, 0.0, 10.0, -30.0])
    eff = np.array([1.0, 0.5, 1.0, 0.0])
    e = math.exp(-5.0)
    t = thrust.copy()
    kernels.lag_thrust(t, u, eff, e, 4)
    assert_allclose(t, eff * u + (thrust - eff * u) * e, rtol=1e-15)
    # A fast thruster (τ = 10 ms) at the mission's 20 Hz: dt/τ = 5, beyond the explicit
    # RK4 limit of 2.785 for the lag; the loop must stay as good as with a slow one.
    v = mission.vehicle
    task = _short(mission.task('hub_hover'), 30.0)
    fast = dataclasses.replace(v, thrusters=dataclasses.replace(v.thrusters,
                                                                time_constant=task.dt / 5.0))
    cfg = v.configuration('vectored_hand')
    r = Rollout(fast, task, kernel='scalar').run([cfg])
    assert not r.diverged[0] and r.steps_done[0] == task.steps
    assert r.rms[0] < 2.0 * Rollout(v, task, kernel='scalar').run([cfg]).rms[0]
    ise, _, _ = reference_rollout(fast, task, cfg)
    assert r.ise[0] == pytest.approx(ise, rel=1e-9)


def test_integral_action_removes_the_offset_of_a_wrong_current_estimate(mission):
    v = mission.vehicle
    task = _short(mission.task('hub_hover'), 60.0)
    pd = dataclasses.replace(v.configuration('vectored_hand'), ki=np.zeros(6))
    pid = v.configuration('vectored_hand')
    wrong = Ensemble.of([Perturbation.from_factors(4, current_error=[0.1, 0.08, 0.0])])
    rollout = Rollout(v, task, kernel='scalar')
    tail = slice(-200, None)
    e_pd = simulate(v, task, pd, ensemble=wrong).error[tail, :3]
    e_pid = simulate(v, task, pid, ensemble=wrong).error[tail, :3]
    assert np.linalg.norm(e_pd, axis=1).mean() > 0.02  # PD: a steady offset
    assert np.linalg.norm(e_pid, axis=1).mean() < 0.2 * np.linalg.norm(e_pd, axis=1).mean()
    assert rollout.run([pid], ensemble=wrong).rms[0] < rollout.run([pd], ensemble=wrong).rms[0]


def test_integral_is_frozen_when_saturated_and_clamped(mission):
    v = mission.vehicle
    law = ControlLaw(v)
    w = np.zeros(6)
    err = np.array([1.0, -2.0, 0.5, 0.1, 0.0, 3.0])
    ki = np.full(6, 0.5)
    assert_allclose(law.integrate(w, err, ki, 0.1, saturated=True), 0.0)
    w1 = law.integrate(w, err, ki, 0.1, saturated=False)
    assert_allclose(w1, np.clip(0.05 * err, -v.integral_limit, v.integral_limit))
    big = w1
    for _ in range(1000):
        big = law.integrate(big, err, ki, 0.1, saturated=False)
    assert np.all(np.abs(big) <= v.integral_limit + 1e-15)
    assert np.any(np.abs(big) == v.integral_limit)


def test_integral_state_starts_from_w0(mission):
    """A rollout given the controller's integral at the task start continues from it."""
    v = mission.vehicle
    task = _short(mission.task('hub_hover'), 5.0)
    cfg = v.configuration('vectored_hand')
    r = Rollout(v, task, kernel='scalar')
    a = r.run([cfg])
    b = r.run([cfg], w0=np.array([0.05, -0.05, 0.0, 0.0, 0.0, 0.01]))
    assert a.ise[0] != b.ise[0]


def test_ensembles_are_reproducible_and_span_the_block(mission):
    v = mission.vehicle
    u = v.uncertainty
    a, b = Ensemble.draw(v, 8, seed=5), Ensemble.draw(v, 8, seed=5)
    assert a.size == 8 and a.sampling == 'lhs'
    for p, q in zip(a.members, b.members, strict=True):
        assert p.to_dict() == q.to_dict()
    assert Ensemble.draw(v, 8, seed=6).members[0].to_dict() != a.members[0].to_dict()
    # Latin hypercube: each factor meets every one of the 8 strata of its range once.
    am = np.array([p.added_mass[0] for p in a.members])
    strata = np.floor(((am - 1.0) / u.added_mass + 1.0) / 2.0 * 8).astype(int)
    assert sorted(strata) == list(range(8))
    assert Ensemble.draw(v, 1, seed=5).members[0].is_nominal
    cs = corners(u, v.thrusters.n)
    groups = sum(getattr(u, g) > 0 for g in ('added_mass', 'linear_damping',
                                              'quadratic_damping', 'mass', 'thrust_coefficient'))
    assert len(cs) == 2 ** (groups + sum(np.asarray(u.current_error) > 0))
    assert len({tuple(np.r_[c.added_mass[0], c.thrust[0], c.current_error]) for c in cs}) == 16


def test_parse_perturbation_names_bad_keys(mission):
    v = mission.vehicle
    p = parse_perturbation('added_mass=1.2,damping=0.8,current_error=0.1:0:0,noise', v)
    assert p.added_mass[0] == 1.2 and p.linear_damping[0] == p.quadratic_damping[0] == 0.8
    assert p.current_error.tolist() == [0.1, 0.0, 0.0] and p.noise_seed == 0
    assert parse_perturbation('seed=3', v).to_dict() == parse_perturbation('seed=3', v).to_dict()
    for bad, word in (('size=2', 'unknown key'), ('mass=x', 'mass'), ('mass=9', 'mass'),
                      ('current_error=1:2', 'north:east:down'), ('seed=3,mass=1.1', 'alone')):
        with pytest.raises(ValueError, match=word):
            parse_perturbation(bad, v)


def test_robust_search_is_deterministic_across_threads(mission):
    v = mission.vehicle
    task = _short(mission.task('hub_hover'), 8.0)
    s = OptimizerSettings(population=8, generations=4, seed=2, ensemble=4)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = optimize(v, task, v.baseline_configuration, s)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = optimize(v, task, v.baseline_configuration, s)
    finally:
        numba.set_num_threads(threads)
    assert_allclose(one.best.to_vector(), two.best.to_vector(), rtol=0, atol=0)
    assert one.best_ensemble == two.best_ensemble
    assert one.best_ensemble.members == 4 + s.adversarial
    assert one.history == two.history
