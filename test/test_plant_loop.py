"""The mission policy driving the simulator's model, all in-process (no ROS).

``flight.fly_mission`` (``MissionPolicy`` + ``Plant`` + ``ControlLaw`` +
``Allocator``) is the node chain without the messages: it must reconfigure
(servos moving, the tracking point moved to the start), settle and fly every
task, and its per-task tracking error must be the in-process rollout's from
the same initial state. ``write_short_mission`` is the short three-task
mission the node and system tests fly as well; it writes the mission's plan
beside it (computed at a tiny budget, once per content).
"""

import hashlib
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from plans import hand_plan

from auv_reconfig.core.flight import fly_mission, refly
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plan import compute_plan, default_plan_path, write_plan
from auv_reconfig.core.policy import (
    Answer,
    MissionPolicy,
    Observation,
    PolicySettings,
    Request,
    mission_tasks,
)

REPO = Path(__file__).resolve().parent.parent

SHORT_MISSION = """\
name: short_turbine
vehicle: {vehicle}
control_rate_hz: 20.0
optimizer: {{population: 16, generations: 6, deadline: 20.0, seed: 3}}
plan: {{population: 32, generations: 10, ensemble: 4, restarts: 1, draws: 2}}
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


PLAN_CACHE = Path(tempfile.gettempdir()) / 'auv_reconfig_test_plans'


def _code_hash():
    h = hashlib.sha256()
    for path in sorted((REPO / 'auv_reconfig' / 'core').glob('*.py')):  # what a plan is made by
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def write_short_mission(directory, plan=True, **replace):
    """Write the short mission into ``directory`` (and its plan beside it); returns its path.

    The plan is computed at the mission's tiny plan budget, in-process, once for
    each mission text and code (cached in the temporary directory: the fingerprint
    a mission checks is of its content, not of where it lies).
    """
    text = SHORT_MISSION.format(vehicle=REPO / 'config' / 'vehicles' / 'rsm.yaml')
    for old, new in replace.items():
        text = text.replace(old, new)
    path = Path(directory) / 'short_mission.yaml'
    path.write_text(text)
    if plan:
        mission = load_mission(path)
        key = hashlib.sha256((text + _code_hash()).encode()).hexdigest()[:24]
        cached = PLAN_CACHE / f'{key}.plan.yaml'
        if not cached.exists():
            PLAN_CACHE.mkdir(parents=True, exist_ok=True)
            write_plan(compute_plan(mission, mission.plan_budget, 50.0), cached)
        shutil.copyfile(cached, default_plan_path(mission))
    return path


@pytest.fixture(scope='module')
def mission(tmp_path_factory):
    return load_mission(write_short_mission(tmp_path_factory.mktemp('mission'), plan=False))


def test_every_task_flown_with_the_rollouts_tracking(mission):
    """Reconfigured at every task change; per-task RMS within 2 % of the rollout from x0."""
    vehicle = mission.vehicle
    hand = vehicle.configuration('vectored_hand')
    tasks = mission_tasks(mission, control_rate_hz=50.0)
    flight = fly_mission(vehicle, tasks, hand_plan(mission, hand), tolerances={})
    records = flight.policy.records
    assert [r.name for r in records] == ['transit', 'survey', 'hover']
    for rec, task in zip(records, tasks, strict=True):
        assert rec.applied and rec.source == 'plan'
        assert rec.metrics.steps == task.steps == rec.steps
        assert rec.angle_error <= math.radians(0.5)
        same = refly(vehicle, task, rec.config, rec.x0, np.array(rec.w0),
                     np.array(rec.thrust0), rec.current)
        assert rec.metrics.rms == pytest.approx(same.rms[0], rel=0.02)
        assert rec.metrics.energy == pytest.approx(same.energy[0], rel=0.05)
    # The first task needed the big servo move from the baseline (90 deg of elevation).
    assert records[0].t_applied - records[0].t_change >= 1.5


def test_a_refinement_is_not_flown_when_the_vehicle_is_not_where_it_assumed(mission):
    """Beyond the tolerance the change flies the plan; after a fault, the contingency."""
    vehicle = mission.vehicle
    hand = vehicle.configuration('vectored_hand')
    tasks = mission_tasks(mission, control_rate_hz=20.0)
    plan = hand_plan(mission, hand)
    t = vehicle.thrusters
    for tolerance, moved, source in ((0.5, 0.3, 'refined'), (0.1, 0.3, 'plan')):
        policy = MissionPolicy(vehicle, tasks, plan, PolicySettings(lookahead_tolerance=
                                                                    tolerance))
        start = np.r_[tasks[0].start_pose()[:3], 0.0, 0.0, 0.0]
        policy.step(Observation(0.0, start, np.zeros(6), np.zeros(t.n), hand.azimuth,
                                hand.elevation))
        req = Request(1000, 'lookahead', 1, tasks[1], plan.configuration('survey'),
                      policy.health, 10.0, 20.0, wall=0.0)
        policy._inflight = req
        policy.answered(req, Answer(True, hand.renamed('ahead'), '', 1.0, 0.5))
        assert 1 in policy._ready
        actions = []
        end = np.r_[tasks[1].start_pose()[:3] + [0.0, moved, 0.0], 0.0, 0.0, 0.0]
        policy._begin(1, Observation(10.0, end, np.zeros(6), np.zeros(t.n), hand.azimuth,
                                     hand.elevation), actions)
        assert policy.record.source == source, (tolerance, moved)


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
