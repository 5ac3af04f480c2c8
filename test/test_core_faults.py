"""Fast tier: the thruster fault model, its detection from the feedback, and the response.

What is tested and why
----------------------
* The plant's fault model: a dead thruster gives no thrust, a weak one a
  fraction, a stuck servo does not move; the rollout and the plant (the
  simulator's model) agree on them.
* Detection from what a vehicle measures (commanded vs measured thrust and
  angle, never the simulator's secret): a dead, a weak and a stuck thruster are
  declared within the stated number of control steps; a healthy vehicle, also
  on perturbed plants (thrust-coefficient and model errors) with sensor noise,
  is never declared faulty over a whole mission task.
* Response: the allocator drops a thruster declared dead in the same step
  (zero command from then on), and re-allocation beats flying on as if nothing
  happened.
* Fault specs from missions and the command line give one-line errors.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from auv_reconfig.core.faults import (
    FaultDetector,
    ThrusterFault,
    ThrusterHealth,
    parse_fault,
    parse_fault_spec,
)
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plant import NodeChain
from auv_reconfig.core.rollout import initial_state
from auv_reconfig.core.uncertainty import Ensemble

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / 'config' / 'missions' / 'tidal_turbine.yaml'
WINDOW = 10  # the detector's default window: the stated detection bound, in steps


@pytest.fixture(scope='module')
def mission():
    return load_mission(MISSION)


def _fly(mission, task, config, fault_at=None, fault=None, perturbation=None, steps=None,
         detect=True):
    """NodeChain over ``task``; ``fault`` injected into the plant at step ``fault_at``."""
    v = mission.vehicle
    chain = NodeChain(v, task, config, initial_state(task, config.tracking_point),
                      perturbation=perturbation, detect=detect)
    ref = task.reference()
    commands = []
    for k in range(steps or task.steps):
        if k == fault_at:
            chain.plant.inject_fault(fault)
        chain.step(ref[0][k], ref[1][k], ref[2][k])
        commands.append(chain.last_command.copy())
    return chain, np.array(commands)


@pytest.mark.parametrize('thruster', ['stern_port', 'bow_vertical'])
def test_a_dead_thruster_is_declared_within_the_window_and_dropped(mission, thruster):
    v = mission.vehicle
    task = mission.task('survey')
    cfg = v.configuration('vectored_hand')
    at = 200
    chain, commands = _fly(mission, task, cfg, at, ThrusterFault(thruster, 'dead',
                                                                 efficiency=0.0), steps=400)
    (k, i, fault), = chain.detections
    assert v.thrusters.names[i] == thruster and fault.kind == 'dead'
    assert at < k <= at + WINDOW + 1
    assert chain.known.efficiency[i] == 0.0
    assert np.all(commands[k:, i] == 0.0)  # allocated around from the step it was declared


def test_a_weak_thruster_is_declared_with_its_efficiency(mission):
    v = mission.vehicle
    task = mission.task('transit')
    cfg = v.configuration('vectored_hand')
    chain, _ = _fly(mission, task, cfg, 300, ThrusterFault('stern_starboard', 'efficiency',
                                                           efficiency=0.4), steps=500)
    (k, i, fault), = chain.detections
    assert fault.kind == 'efficiency' and fault.efficiency == pytest.approx(0.4, abs=0.05)
    assert 300 < k <= 300 + WINDOW + 1


def test_a_stuck_servo_is_declared_at_its_angle(mission):
    v = mission.vehicle
    task = dataclasses.replace(mission.task('hub_hover'), duration=30.0)
    cfg = v.configuration('vectored_hand')
    chain = NodeChain(v, task, cfg, initial_state(task, cfg.tracking_point), detect=True)
    ref = task.reference()
    for k in range(100):
        chain.step(ref[0][k], ref[1][k], ref[2][k])
    chain.plant.inject_fault(ThrusterFault('stern_vertical', 'stuck'))
    stuck_at = chain.plant.elevation[3]
    turned = dataclasses.replace(cfg, elevation=cfg.elevation + np.radians([0, 0, 0, 30]))
    chain.apply(turned)  # the servo is asked to move and does not
    for k in range(100, 140):
        chain.step(ref[0][k], ref[1][k], ref[2][k])
    (k, i, fault), = chain.detections
    assert i == 3 and fault.kind == 'stuck_at' and 100 < k <= 100 + 5 + 1
    assert fault.elevation == pytest.approx(stuck_at)
    assert chain.plant.elevation[3] == stuck_at


@pytest.mark.parametrize('draw', range(4))
def test_no_false_detection_on_healthy_perturbed_noisy_plants(mission, draw):
    """A whole survey on a plant of the uncertainty block, noisy sensors: nothing declared."""
    v = mission.vehicle
    truth = Ensemble.draw(v, 4, seed=11).members[draw]
    cfg = v.configuration('vectored_hand')
    for task in mission.tasks:
        chain, _ = _fly(mission, task, cfg, perturbation=truth)
        assert chain.detections == [], (task.name, chain.detections, truth.describe())


def test_reallocation_beats_flying_on_blind(mission):
    """After a dead stern thruster, dropping it tracks better than commanding it still."""
    v = mission.vehicle
    task = mission.task('hub_hover')
    cfg = v.configuration('vectored_hand')
    fault = ThrusterFault('stern_port', 'dead', efficiency=0.0)
    blind, _ = _fly(mission, task, cfg, 100, fault, detect=False)
    react, _ = _fly(mission, task, cfg, 100, fault, detect=True)
    assert react.metrics.rms < blind.metrics.rms


def test_health_model():
    h = ThrusterHealth.healthy(4)
    assert not h.any_fault and h.available.all()
    h = h.with_fault(1, ThrusterFault('b', 'dead', efficiency=0.0), 0.1, 0.2)
    h = h.with_fault(2, ThrusterFault('c', 'stuck'), 0.3, -0.4)
    h = h.with_fault(3, ThrusterFault('d', 'stuck_at', azimuth=0.5, elevation=0.6), 0.0, 0.0)
    assert h.any_fault and h.available.tolist() == [True, False, True, True]
    az, el = h.angles(np.zeros(4), np.zeros(4))
    assert az.tolist() == [0.0, 0.0, 0.3, 0.5] and el.tolist() == [0.0, 0.0, -0.4, 0.6]
    assert not h.cleared(1).cleared(2).cleared(3).any_fault
    with pytest.raises(ValueError, match='efficiency'):
        ThrusterFault('a', 'efficiency', efficiency=1.5)
    with pytest.raises(ValueError, match='health.efficiency'):
        ThrusterHealth.from_arrays([2.0, 1, 1, 1], [0, 0, 0, 0], [0] * 4, [0] * 4)


def test_fault_specs_name_what_is_wrong(mission):
    t = mission.vehicle.thrusters
    f = parse_fault_spec('bow_vertical@survey:20', t)
    assert (f.task, f.time, f.fault.kind, f.fault.thruster) == ('survey', 20.0, 'dead',
                                                                'bow_vertical')
    f = parse_fault_spec('stern_port=efficiency:0.5@transit:3.5', t)
    assert f.fault.efficiency == 0.5 and f.time == 3.5
    f = parse_fault_spec('stern_vertical=stuck_at:10,20@hub_hover:1', t)
    assert f.fault.azimuth == pytest.approx(math.radians(10))
    for bad, word in (('nope@survey:1', "no thruster 'nope'"), ('bow_vertical@survey', 'expected'),
                      ('bow_vertical@survey:x', 'seconds'),
                      ('bow_vertical=efficiency:2@survey:1', r'\[0, 1\]'),
                      ('bow_vertical=broken@survey:1', 'kind'),
                      ('bow_vertical=stuck_at:200,0@survey:1', 'outside the bounds')):
        with pytest.raises(ValueError, match=word):
            parse_fault_spec(bad, t)
    with pytest.raises(ValueError, match='value'):
        parse_fault(t, 'bow_vertical', 'efficiency', value=None)


def test_mission_file_faults_are_validated(tmp_path, mission):
    text = MISSION.read_text().replace('vehicle: ../vehicles/rsm.yaml',
                                       f'vehicle: {REPO / "config/vehicles/rsm.yaml"}')
    good = tmp_path / 'm.yaml'
    good.write_text(text + 'faults:\n  - {task: survey, time: 20, thruster: bow_vertical, '
                    'kind: dead}\n')
    (f,) = load_mission(good).faults
    assert f.task == 'survey' and f.fault.kind == 'dead'
    bad = tmp_path / 'b.yaml'
    bad.write_text(text + 'faults:\n  - {task: survey, time: 20, thruster: nope, kind: dead}\n')
    with pytest.raises(ValueError, match=r"faults\[0\].thruster: no thruster 'nope'"):
        load_mission(bad)
    late = tmp_path / 'l.yaml'
    late.write_text(text + 'faults:\n  - {task: hub_hover, time: 99, thruster: bow_vertical, '
                    'kind: dead}\n')
    with pytest.raises(ValueError, match=r'faults\[0\].time'):
        load_mission(late)


def test_detector_needs_excitation():
    """No command, no evidence: a thruster that is never asked for thrust is not judged."""
    from auv_reconfig.core.vehicle import load_vehicle

    v = load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')
    d = FaultDetector(v.thrusters, 0.05)
    z = np.zeros(4)
    for _ in range(50):
        assert d.update(z, z, z, z, z, z) == []


@pytest.mark.parametrize('field, value, why', [
    ('elevation', [0.0, 0.0, 0.0], 'elevation: need 4 values (one per thruster), got 3'),
    ('command', [0.0] * 5, 'command: need 4 values (one per thruster), got 5'),
    ('az_target', 'north', 'az_target: need 4 numbers'),
    ('thrust', [[0.0, 0.0], [0.0]], 'thrust: need 4 numbers'),
])
def test_detector_names_an_input_of_the_wrong_size(field, value, why):
    from auv_reconfig.core.vehicle import load_vehicle

    v = load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')
    d = FaultDetector(v.thrusters, 0.05)
    args = dict.fromkeys(('command', 'thrust', 'azimuth', 'elevation', 'az_target',
                          'el_target'), np.zeros(4))
    args[field] = value
    with pytest.raises(ValueError) as err:
        d.update(**args)
    assert str(err.value).startswith(why), err.value
