"""core.plant: the simulator's single-vehicle model against the optimiser's rollout.

Fast tier: no ROS. The closed loop built from Plant + ControlLaw + Allocator,
stepped one call at a time as the nodes do, must be the compiled rollout step
for step; the orientation servos must respect their rate limit and time
constant.
"""

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from auv_reconfig.core.plant import Plant, fly_task
from auv_reconfig.core.rollout import Rollout, initial_state
from auv_reconfig.core.tasks import Task
from auv_reconfig.core.thrusters import control_matrix
from auv_reconfig.core.vehicle import load_vehicle

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')


@pytest.mark.parametrize('kind', ['transit', 'survey'])
def test_stepped_plant_is_the_rollout(vehicle, kind):
    """Same state, same metrics as ``Rollout.run`` to rounding, for a vectored layout."""
    if kind == 'transit':
        task = Task(name='t', kind='transit', dt=0.05, start=(0.0, 0.0, 3.0),
                    goal=(3.0, 1.0, 4.0), speed=0.4, current=(0.1, -0.05, 0.0))
    else:
        task = Task(name='s', kind='survey', dt=0.02, center=(0.0, 0.0, 5.0), radius=2.0,
                    turns=0.25, speed=0.3, start_angle=math.pi, current=(0.05, 0.1, 0.0))
    config = vehicle.configuration('vectored_hand')
    x0 = initial_state(task, config.tracking_point) + np.r_[0.02, -0.01, 0.0, 0, 0, 0.01,
                                                            np.zeros(6)]
    result = Rollout(vehicle, task).run([config], x0=x0)
    plant, metrics = fly_task(vehicle, task, config, x0)
    assert metrics.steps == task.steps
    assert_allclose(metrics.rms, result.rms[0], rtol=1e-9)
    assert_allclose(metrics.energy, result.energy[0], rtol=1e-9)
    assert_allclose(plant.x, result.final[0, :plant.x.size], rtol=1e-9, atol=1e-12)


def test_servo_is_rate_limited_first_order(vehicle):
    """A 90 deg move: never faster than max_rate, then the first-order tail; B follows."""
    t = vehicle.thrusters
    dt = 0.02
    plant = Plant(vehicle, dt, np.zeros(t.n), np.zeros(t.n))
    plant.reset(np.r_[0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    target = np.full(t.n, math.radians(90.0))
    plant.set_angle_targets(np.zeros(t.n), target)
    rates, reached = [], None
    for k in range(int(6.0 / dt)):
        plant.step(np.zeros(t.n))
        rates.append(np.max(np.abs(plant.elevation_rate)))
        assert_allclose(plant.B, control_matrix(t.positions, plant.azimuth, plant.elevation))
        if reached is None and plant.angles_reached(math.radians(0.2)):
            reached = (k + 1) * dt
    assert max(rates) <= t.max_rate * (1 + 1e-12)
    assert max(rates) == pytest.approx(t.max_rate)  # the limit is what binds at first
    # Rate-limited to within ω τ of the target, then exponential: ω τ -> 0.2 deg.
    slew = (math.pi / 2 - t.max_rate * t.servo_time_constant) / t.max_rate
    tail = t.servo_time_constant * math.log(
        math.degrees(t.max_rate * t.servo_time_constant) / 0.2)
    assert reached == pytest.approx(slew + tail, abs=0.15)
    assert np.all(plant.elevation <= target + 1e-12)  # first order: no overshoot


def test_servo_targets_are_clipped_to_the_bounds(vehicle):
    """A target beyond a thruster's range is clipped, as the hardware stops would."""
    t = vehicle.thrusters
    plant = Plant(vehicle, 0.05, np.zeros(t.n), np.zeros(t.n))
    plant.set_angle_targets(np.full(t.n, 3.0), np.zeros(t.n))
    assert_allclose(plant.azimuth_target, t.az_max)


def test_bad_inputs_name_the_field(vehicle):
    """Wrong sizes or non-finite values raise ValueError naming what was wrong."""
    t = vehicle.thrusters
    with pytest.raises(ValueError, match='^dt: '):
        Plant(vehicle, 0.0, np.zeros(t.n), np.zeros(t.n))
    plant = Plant(vehicle, 0.05, np.zeros(t.n), np.zeros(t.n))
    with pytest.raises(ValueError, match='^thrust command: needs 4'):
        plant.step(np.zeros(3))
    with pytest.raises(ValueError, match='^current: '):
        plant.set_current([0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match='^target azimuth: '):
        plant.set_angle_targets(np.zeros(2), np.zeros(t.n))
    with pytest.raises(ValueError, match='^eta: '):
        plant.reset(np.zeros(5))


def test_commands_are_clipped_and_reset_restarts_time(vehicle):
    """An ESC cannot exceed its limits; reset puts time back to zero."""
    t = vehicle.thrusters
    plant = Plant(vehicle, 0.05, np.zeros(t.n), np.zeros(t.n))
    plant.reset(np.r_[0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    for _ in range(100):
        plant.step(np.full(t.n, 1e4))
    assert np.all(plant.thrust <= t.max_forward + 1e-9)
    assert plant.time == pytest.approx(5.0)
    plant.reset(np.r_[1.0, 2.0, 3.0, 0.0, 0.0, 0.5])
    assert plant.time == 0.0
    assert_allclose(plant.eta, [1.0, 2.0, 3.0, 0.0, 0.0, 0.5])
    assert not plant.diverged()
