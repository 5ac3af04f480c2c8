"""One check of a configuration, wherever it comes from (fast tier, no ROS).

``configuration.check_configuration`` is what a plan's genomes, a Reconfigure
request's configuration (``ros.conversions.config_from_msg``) and the
controller's gains are held to; the YAML loader applies the same integral rule
(``unstable_integral``) and the same angle tolerance (``ANGLE_TOLERANCE``) to a
file's degrees. Checked: every rule fires with the field named, an angle within
the tolerance of a bound is snapped onto it (the input is not changed), and the
loader and the check refuse the same integral gains in the same words.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from auv_reconfig.core.configuration import (
    ANGLE_TOLERANCE,
    check_configuration,
    load_configuration,
    unstable_integral,
)
from auv_reconfig.core.schema import ConfigError, Fields
from auv_reconfig.core.vehicle import load_vehicle

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')


def test_a_good_configuration_passes_unchanged(vehicle):
    c = vehicle.baseline_configuration
    out = check_configuration(c, vehicle)
    for key in ('azimuth', 'elevation', 'kp', 'kd', 'ki', 'tracking_point'):
        np.testing.assert_array_equal(getattr(out, key), getattr(c, key))


def test_an_angle_within_the_tolerance_is_snapped_onto_its_bound(vehicle):
    c = vehicle.baseline_configuration
    hi = vehicle.thrusters.az_max[0]
    az = c.azimuth.copy()
    az[0] = hi + 0.5 * ANGLE_TOLERANCE
    near = c.__class__(name='near', azimuth=az, elevation=c.elevation, kp=c.kp, kd=c.kd,
                       ki=c.ki, tracking_point=c.tracking_point)
    assert check_configuration(near, vehicle).azimuth[0] == hi
    assert near.azimuth[0] == hi + 0.5 * ANGLE_TOLERANCE  # the input is not changed
    az[0] = hi + 2 * ANGLE_TOLERANCE
    far = near.__class__(**{**near.__dict__, 'azimuth': az})
    with pytest.raises(ConfigError, match=r'^current\.azimuth\[0\]: .* outside the bounds'):
        check_configuration(far, vehicle, prefix='current.')


@pytest.mark.parametrize('key, value, words', [
    ('azimuth', [0.0], r'azimuth: needs 4 angles'),
    ('kp', [1.0] * 5, r'kp: needs 6 gains'),
    ('kd', [-1.0] * 6, r'kd: gains must be in \[0, 100\]'),
    ('ki', [math.nan] * 6, r'ki: must be finite'),
    ('tracking_point', [0.0, 0.0, 11.0], r'tracking_point: must be within ±10 m'),
    ('ki', [100.0] * 6, r'ki\[0\]: 100 must be below kp\*kd = '),
])
def test_each_rule_names_its_field(vehicle, key, value, words):
    c = vehicle.baseline_configuration
    bad = c.__class__(**{**c.__dict__, key: np.array(value)})
    with pytest.raises(ConfigError, match=f'^plan.yaml: {words}'):
        check_configuration(bad, vehicle, source='plan.yaml')


def test_the_integral_rule_is_the_routh_limit():
    assert unstable_integral([2.0] * 6, [3.0] * 6, [5.9] * 6) is None
    i, why = unstable_integral([2.0] * 6, [3.0] * 6, [1.0, 1.0, 6.0, 1.0, 1.0, 1.0])
    assert i == 2 and why.startswith('6 must be below kp*kd = 6 ')
    assert unstable_integral([0.0] * 6, [0.0] * 6, [0.0] * 6) is None  # the PD law


def test_the_loader_and_the_check_refuse_the_same_gains_in_the_same_words(vehicle):
    mapping = {'azimuth_deg': [0.0] * 4, 'elevation_deg': [0.0] * 4, 'kp': [1.0] * 6,
               'kd': [2.0] * 6, 'ki': [0.5, 0.5, 0.5, 2.5, 0.5, 0.5],
               'tracking_point': [0.0, 0.0, 0.0]}
    with pytest.raises(ConfigError) as loaded:
        load_configuration(Fields(mapping, 'c.yaml'), vehicle.thrusters)
    c = vehicle.baseline_configuration
    same = c.__class__(**{**c.__dict__, 'kp': np.ones(6), 'kd': np.full(6, 2.0),
                          'ki': np.array(mapping['ki'])})
    with pytest.raises(ConfigError) as checked:
        check_configuration(same, vehicle, source='c.yaml')
    assert str(loaded.value).endswith(str(checked.value).split('ki[3]: ', 1)[1])
    assert 'ki[3]: 2.5 must be below kp*kd = 2 ' in str(checked.value)
