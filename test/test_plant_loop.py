"""The supervisor's mission logic driving the simulator's model, all in-process (no ROS).

``MissionSequencer`` + ``Plant`` + ``ControlLaw`` + ``Allocator`` is the node
chain without the messages: it must hold, reconfigure (servos moving), settle
and fly every task, and its per-task tracking error must be the in-process
rollout's from the same initial state. ``write_short_mission`` is the short
three-task mission the node and system tests fly as well.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from auv_reconfig.core.allocation import Allocator
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plant import ControlLaw, Plant
from auv_reconfig.core.rollout import Rollout, initial_state
from auv_reconfig.core.sequencer import MissionSequencer, mission_tasks

REPO = Path(__file__).resolve().parent.parent

SHORT_MISSION = """\
name: short_turbine
vehicle: {vehicle}
control_rate_hz: 20.0
optimizer: {{population: 16, generations: 6, deadline: 20.0, seed: 3}}
tasks:
  - name: transit
    kind: transit
    start: [0.0, 0.0, 3.0]
    goal: [3.0, 0.0, 3.5]
    speed: 0.4
    current: [0.1, 0.05, 0.0]
  - name: survey
    kind: survey
    center: [5.0, 0.0, 3.5]
    radius: 2.0
    turns: 0.25
    start_angle_deg: 180.0
    speed: 0.3
    current: [0.05, 0.1, 0.0]
  - name: hover
    kind: station_keeping
    goal: [5.0, -1.6, 3.5]
    yaw_deg: 90.0
    duration: 9.0
    current: [-0.1, 0.05, 0.0]
"""


def write_short_mission(directory, **replace):
    """Write the short mission into ``directory``; returns its path."""
    text = SHORT_MISSION.format(vehicle=REPO / 'config' / 'vehicles' / 'rsm.yaml')
    for old, new in replace.items():
        text = text.replace(old, new)
    path = Path(directory) / 'short_mission.yaml'
    path.write_text(text)
    return path


def fly(mission, tasks, choose, lookahead=False):
    """Run the sequencer over ``tasks`` with the model in the loop; ``choose(task)`` answers.

    With ``lookahead`` the answer for the next task is given (at once) when a task starts.
    """
    vehicle = mission.vehicle
    base = vehicle.baseline_configuration
    dt = tasks[0].dt
    plant = Plant(vehicle, dt, base.azimuth, base.elevation, tasks[0].current)
    x0 = initial_state(tasks[0], base.tracking_point)
    plant.reset(x0[:6], x0[6:])
    law = ControlLaw(vehicle)
    alloc = Allocator(vehicle.thrusters, vehicle.allocation_weights, base.azimuth,
                      base.elevation)
    seq = MissionSequencer(vehicle, tasks, base, settle_time=2.0, start_tolerance=0.05,
                           settle_timeout=60.0, angle_tolerance=math.radians(0.2),
                           lookahead=lookahead)
    cfg = base
    current = np.asarray(tasks[0].current, dtype=float)
    ref = (x0[:6], np.zeros(6), np.zeros(6))
    w = np.zeros(6)
    for _ in range(200000):
        alloc.set_angles(plant.azimuth, plant.elevation)
        tau, e = law(plant.x[:6], plant.x[6:12], *ref, cfg.kp, cfg.kd, cfg.tracking_point,
                     current, w)
        result = alloc.solve(tau)
        u = result.thrust
        ref, actions = seq.step(plant.time, plant.eta, plant.nu, plant.thrust, plant.azimuth,
                                plant.elevation, wall=0.0, integral=w)
        # The controller's integral action, as in the node: frozen on saturated steps.
        w = law.integrate(w, e, cfg.ki, dt, result.saturated)
        for action, arg in actions:
            if action == 'request':
                plant.set_current(arg.current)
                current = np.asarray(arg.current, dtype=float)
                config = choose(arg)
                _, cfg = seq.answer(config is not None, config, 'test', wall=0.0,
                                    t=plant.time)
                plant.set_angle_targets(cfg.azimuth, cfg.elevation)
                w = np.zeros(6)  # a new configuration clears the integral (controller node)
            elif action == 'lookahead':
                ev = seq.lookahead_request(arg, plant.time, 0.0)
                seq.lookahead_answer(arg, ev, True, choose(tasks[arg]), 'ahead', 0.0,
                                     t=plant.time)
            elif action == 'apply':  # a ready look-ahead answer, applied at the task change
                plant.set_current(seq.task.current)
                current = np.asarray(seq.task.current, dtype=float)
                cfg = arg
                plant.set_angle_targets(cfg.azimuth, cfg.elevation)
                w = np.zeros(6)
        if seq.phase == 'done':
            return seq
        plant.step(u)
    raise AssertionError('the mission did not end')


@pytest.fixture(scope='module')
def mission(tmp_path_factory):
    return load_mission(write_short_mission(tmp_path_factory.mktemp('mission')))


def test_every_task_flown_with_the_rollouts_tracking(mission):
    """Reconfigured at every task change; per-task RMS within 2 % of the rollout from x0."""
    vehicle = mission.vehicle
    hand = vehicle.configuration('vectored_hand')
    tasks = mission_tasks(mission, control_rate_hz=50.0)
    seq = fly(mission, tasks, lambda task: hand.renamed(f'{task.name}_cfg'))
    assert [r.name for r in seq.records] == ['transit', 'survey', 'hover']
    for rec, task in zip(seq.records, tasks, strict=True):
        assert rec.success and rec.applied
        assert rec.metrics.steps == task.steps == rec.steps
        assert rec.angle_error <= math.radians(0.2)
        assert rec.t_start - rec.t_change >= 2.0  # servos and settling take time
        same = Rollout(vehicle, task).run([rec.config], x0=np.array(rec.x0),
                                          w0=np.array(rec.w0))
        assert rec.metrics.rms == pytest.approx(same.rms[0], rel=0.02)
        assert rec.metrics.energy == pytest.approx(same.energy[0], rel=0.05)
    # The first task needed the big servo move from the baseline (90 deg of elevation).
    assert seq.records[0].t_applied - seq.records[0].t_answer >= 1.5


def test_lookahead_answers_make_task_changes_short(mission):
    """Asked ahead: after the first task, a change takes only the servos and the settle."""
    vehicle = mission.vehicle
    hand = vehicle.configuration('vectored_hand')
    tilted = dataclasses.replace(hand, name='tilted',
                                 elevation=hand.elevation + np.radians([10, -10, 0, 0]))
    tasks = mission_tasks(mission, control_rate_hz=50.0)
    configs = {'transit': hand, 'survey': tilted, 'hover': hand}
    seq = fly(mission, tasks, lambda task: configs[task.name].renamed(f'{task.name}_cfg'),
              lookahead=True)
    triggers = [e.trigger for e in seq.events]
    assert triggers == ['task_change', 'look_ahead', 'look_ahead']
    for rec in seq.records[1:]:
        assert rec.success and rec.applied and rec.metrics.steps == rec.steps
        # The servos turn 10 deg in about 0.5 s; the settle is 2 s: well under 6 s.
        assert rec.t_start - rec.t_change <= 6.0, rec.name
        assert rec.config.name == f'{rec.name}_cfg'
    assert seq.records[0].t_start - seq.records[0].t_change >= 2.0


def test_a_lookahead_answer_is_dropped_when_the_vehicle_is_not_where_it_assumed(mission):
    """Beyond the tolerance (or after a fault) the change falls back to hold and ask."""
    vehicle = mission.vehicle
    tasks = mission_tasks(mission, control_rate_hz=20.0)
    seq = MissionSequencer(vehicle, tasks, vehicle.baseline_configuration,
                           lookahead_tolerance=0.0)
    ev = seq.lookahead_request(1, 0.0, 0.0)
    seq.index = 0
    seq.lookahead_answer(1, ev, True, vehicle.configuration('vectored_hand'), 'ahead', 0.0)
    actions = []
    seq._begin(1, 10.0, 0.0, actions, np.r_[tasks[1].start_pose()[:3] + [0.0, 0.3, 0.0],
                                             0.0, 0.0, 0.0])
    assert actions[0][0] == 'request' and seq.event.trigger == 'task_change'
    seq2 = MissionSequencer(vehicle, tasks, vehicle.baseline_configuration)
    seq2.index = 0
    seq2.lookahead_answer(1, seq2.lookahead_request(1, 0.0, 0.0), True,
                          vehicle.configuration('vectored_hand'), 'ahead', 0.0)
    seq2.fault(seq2.health, 5.0, 'a thruster died')  # the answer assumed the old health
    actions = []
    seq2._begin(1, 10.0, 0.0, actions, np.r_[tasks[1].start_pose()[:3], 0.0, 0.0, 0.0])
    assert actions[0][0] == 'request'


def test_failed_reconfiguration_keeps_the_configuration(mission):
    """No answer: the current configuration stays, the record says so, the task still runs."""
    tasks = mission_tasks(mission, control_rate_hz=20.0, task_count=1)
    seq = fly(mission, tasks, lambda task: None)
    (rec,) = seq.records
    assert not rec.success and not rec.applied
    assert rec.config is rec.old_config is mission.vehicle.baseline_configuration
    assert rec.metrics.steps == tasks[0].steps


def test_mission_tasks_options(mission):
    """Rate override changes dt only; task_count keeps the first tasks; bad values named."""
    tasks = mission_tasks(mission, 50.0, 2)
    assert [t.name for t in tasks] == ['transit', 'survey']
    assert tasks[0].dt == pytest.approx(0.02)
    assert tasks[0].total_duration() == pytest.approx(mission.tasks[0].total_duration())
    with pytest.raises(ValueError, match='control_rate_hz'):
        mission_tasks(mission, 0.5)
    with pytest.raises(ValueError, match='task_count'):
        mission_tasks(mission, 0.0, -1)
