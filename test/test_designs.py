"""Fast tier: the study's fixed-angle baselines and its plants beyond the design block.

What is tested and why
----------------------
* The joint fixed-angle design (one angle set for the mission, gains per task,
  ``designs.optimize_joint``) is at least as good as the held one (the static
  design's angles with gains re-tuned per task) on the nominal objective: it
  starts from it and keeps it unless it finds better. Scored here with K = 1,
  where the search's objective is the nominal one, it must never be worse; every
  task's configuration shares the same angles; the search is deterministic.
* The ``stress:`` block of a vehicle file: loaded, each half-width at least the
  design block's (else a ValueError naming the field and value), its factor
  ranges ordered; absent means None.
* The stress set lies beyond the design block and inside the stress block,
  reproducibly from its seed, with the thrust-lag and servo factors varied; the
  one-axis sweep moves one axis at a time to the levels it says.
* ``score_design`` reports the stress columns, and a reconfigured design pays
  for its slew from the previous task's angles on the stress plants (a static
  one does not move).
"""

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.testing import assert_array_equal

from auv_reconfig.core.designs import (
    SWEEP_AXES,
    SWEEP_LEVELS,
    gains_only,
    optimize_joint,
    optimize_static,
    score_design,
    score_sweep,
    slew_time,
    stress_set,
    sweep,
)
from auv_reconfig.core.designs import test_set as held_out_set
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import OptimizerSettings, evaluate
from auv_reconfig.core.schema import ConfigError
from auv_reconfig.core.vehicle import load_vehicle

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / "config" / "missions" / "tidal_turbine.yaml"
RSM = REPO / "config" / "vehicles" / "rsm.yaml"


@pytest.fixture(scope="module")
def mission():
    m = load_mission(MISSION)
    # Short tasks: the properties do not depend on the length.
    return dataclasses.replace(m, tasks=tuple(dataclasses.replace(t, duration=6.0)
                                              for t in m.tasks))


def _nominal_sum(vehicle, tasks, configs, settings):
    return sum(evaluate(vehicle, t, [c], settings)[0].objective
               for t, c in zip(tasks, configs, strict=True))


def test_joint_is_at_least_as_good_as_held_on_the_nominal_objective(mission):
    v = mission.vehicle
    tasks = mission.tasks
    settings = OptimizerSettings(population=10, generations=4, ensemble=1, seed=3)
    static = optimize_static(v, tasks, v.baseline_configuration, settings).best
    held = [gains_only(v, t, static, settings).best for t in tasks]
    joint = optimize_joint(v, tasks, [held, [static] * len(tasks)], settings)
    assert len(joint.configs) == len(tasks)
    for c in joint.configs:  # one angle set for the mission
        assert_array_equal(c.azimuth, joint.configs[0].azimuth)
        assert_array_equal(c.elevation, joint.configs[0].elevation)
    j = _nominal_sum(v, tasks, joint.configs, settings)
    h = _nominal_sum(v, tasks, held, settings)
    s = _nominal_sum(v, tasks, [static] * len(tasks), settings)
    assert j <= h <= s
    assert joint.evaluations >= settings.population * settings.generations * len(tasks)
    again = optimize_joint(v, tasks, [held, [static] * len(tasks)], settings)
    for a, b in zip(joint.configs, again.configs, strict=True):
        assert_array_equal(a.to_vector(), b.to_vector())


def test_joint_warm_starts_must_share_their_angles(mission):
    v = mission.vehicle
    tasks = mission.tasks
    settings = OptimizerSettings(population=6, generations=1)
    mixed = [v.configuration("rsm_fixed"), v.configuration("vectored_hand"),
             v.configuration("rsm_fixed")]
    with pytest.raises(ValueError, match=r"starts\[0\]"):
        optimize_joint(v, tasks, [mixed], settings)
    with pytest.raises(ValueError, match="one configuration per task"):
        optimize_joint(v, tasks, [mixed[:2]], settings)


def _vehicle_copy(tmp_path, edit):
    data = copy.deepcopy(yaml.safe_load(RSM.read_text(encoding="utf-8")))
    edit(data)
    path = tmp_path / "vehicle.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def test_the_stress_block_loads_and_lies_beyond_the_design_block(tmp_path):
    v = load_vehicle(RSM)
    s = v.stress
    assert s.block.added_mass >= v.uncertainty.added_mass
    assert s.time_constant == (0.5, 2.0) and s.servo_rate == (0.25, 1.0)
    assert load_vehicle(_vehicle_copy(tmp_path, lambda d: d.pop("stress"))).stress is None

    def narrower(d):
        d["stress"]["linear_damping"] = 0.1

    with pytest.raises(ConfigError) as info:
        load_vehicle(_vehicle_copy(tmp_path, narrower))
    assert info.value.field == "stress.linear_damping" and info.value.value == 0.1
    assert "at least the uncertainty block's" in str(info.value)

    def reversed_range(d):
        d["stress"]["servo_rate"] = [1.0, 0.5]

    with pytest.raises(ConfigError) as info:
        load_vehicle(_vehicle_copy(tmp_path, reversed_range))
    assert info.value.field == "stress.servo_rate"

    def unknown(d):
        d["stress"]["servo_rat"] = [0.5, 1.0]

    with pytest.raises(ConfigError, match="servo_rat"):
        load_vehicle(_vehicle_copy(tmp_path, unknown))


def test_stress_set_is_beyond_the_design_block_and_reproducible():
    v = load_vehicle(RSM)
    a, b = stress_set(v, 64), stress_set(v, 64)
    assert [p.to_dict() for p in a.members] == [p.to_dict() for p in b.members]
    am = np.array([p.added_mass for p in a.members])
    err = np.array([p.current_error for p in a.members])
    tc = np.array([p.time_constant for p in a.members])
    sr = np.array([p.servo_rate for p in a.members])
    u, s = v.uncertainty, v.stress
    assert np.abs(am - 1).max() > u.added_mass and np.abs(am - 1).max() <= s.block.added_mass
    assert np.abs(err[:, 0]).max() > u.current_error[0]
    assert np.all(np.abs(err) <= np.asarray(s.block.current_error) + 1e-12)
    assert tc.min() < 0.7 and tc.max() > 1.4 and np.all((tc >= 0.5) & (tc <= 2.0))
    assert sr.min() < 0.4 and np.all((sr >= 0.25) & (sr <= 1.0))
    assert a.noise.position == s.block.sensor_noise.position
    assert all(p.noise_seed >= 0 for p in a.members)
    test = held_out_set(v, 4)
    assert {p.noise_seed for p in test.members}.isdisjoint(
        {p.noise_seed for p in a.members} - {-1})


def test_sweep_moves_one_axis_at_a_time():
    v = load_vehicle(RSM)
    plan = sweep(v)
    assert plan.levels == SWEEP_LEVELS
    for axis in SWEEP_AXES:
        for lam in SWEEP_LEVELS:
            key, members = plan.index[(axis, lam)]
            ens = {"exact": plan.exact, "servo": plan.servo}.get(key) or plan.noisy[key]
            for i in members:
                p = ens.members[i]
                moved = {"added_mass": not np.all(p.added_mass == 1),
                         "linear_damping": not np.all(p.linear_damping == 1),
                         "quadratic_damping": not np.all(p.quadratic_damping == 1),
                         "mass": p.mass != 1, "thrust_coefficient": not np.all(p.thrust == 1),
                         "current_error": bool(np.any(p.current_error)),
                         "sensor_noise": p.noise_seed >= 0,
                         "thrust_time_constant": p.time_constant != 1,
                         "servo_rate": p.servo_rate != 1}
                assert [a for a, m in moved.items() if m] == [axis], (axis, lam)
    _, members = plan.index[("added_mass", 2.0)]
    assert sorted(plan.exact.members[i].added_mass[0] for i in members) == pytest.approx(
        [1 - 2 * 0.3, 1 + 2 * 0.3])
    _, members = plan.index[("thrust_time_constant", 1.0)]
    assert sorted(plan.exact.members[i].time_constant for i in members) == [0.5, 2.0]
    assert plan.noisy[0.5].noise.position == pytest.approx(0.5 * 0.02)


def test_stress_columns_and_the_slew_without_waiting(mission):
    v = mission.vehicle
    task = mission.task("survey")
    settings = OptimizerSettings()
    tests, stress = held_out_set(v, 2), stress_set(v, 8)
    config = v.configuration("vectored_hand")
    start = v.configuration("rsm_fixed")
    a0 = np.r_[start.azimuth, start.elevation]
    still = score_design(v, task, config, settings, tests, stress)
    own = score_design(v, task, config, settings, tests, stress,
                       np.r_[config.azimuth, config.elevation])
    slewed = score_design(v, task, config, settings, tests, stress, a0)
    for key in ("stress_mean_rms", "stress_p95_rms", "stress_worst_rms", "stress_lost",
                "stress_plants", "stress_mean_energy"):
        assert key in still
    assert still["stress_plants"] == 8
    assert still["stress_mean_rms"] <= still["stress_p95_rms"] <= still["stress_worst_rms"]
    assert own == still and not own["slews"] and slewed["slews"]
    # As the mission flies it (the servos have arrived) the start angles change nothing;
    # without waiting the slew costs tracking.
    for key in ("objective", "test_mean_rms", "lost", "stress_mean_rms", "stress_lost"):
        assert slewed[key] == still[key]
    assert slewed["nowait_mean_rms"] > still["stress_mean_rms"]
    assert slewed["slew_deg"] == pytest.approx(90.0)
    # 90 degrees at 60 deg/s is at least 1.5 s; a quarter of the speed at least 6 s.
    assert 1.5 < slewed["slew_time_rated"] < slewed["slew_time_slowest"]
    assert slewed["slew_time_slowest"] > 6.0
    plan = sweep(v)
    figures = score_sweep(v, task, config, settings, plan)
    assert set(figures) == set(SWEEP_AXES)
    assert all(set(f) == {f"{lam:g}" for lam in SWEEP_LEVELS} for f in figures.values())
    # Without a slew the servo rate does not act.
    assert all(f["lost"] == 0 for f in figures["servo_rate"].values())
    slow = score_sweep(v, task, config, settings, plan, a0)["servo_rate"]
    assert slow["2"]["worst_rms"] > figures["servo_rate"]["2"]["worst_rms"]


def test_slew_time_follows_the_rate_limit(mission):
    v = mission.vehicle
    n = v.thrusters.n
    a0, a1 = np.zeros(2 * n), np.zeros(2 * n)
    a1[0] = np.radians(120.0)
    t = slew_time(v, a0, a1, 0.05)
    # Rate-limited at 60 deg/s for most of the way, then the first-order tail.
    assert 2.0 < t < 2.0 + 6 * v.thrusters.servo_time_constant
    # At half the speed the rate-limited part takes twice as long, the tail as long.
    assert t + 1.5 < slew_time(v, a0, a1, 0.05, rate=0.5) < 2 * t
    assert slew_time(v, a0, a0, 0.05) == 0.0
