"""The mission policy (``core.policy``), flown in-process (``core.flight``): no ROS.

What is tested and why
----------------------
* A mission flies its plan: every task starts with the plan's configuration,
  at once (no task waits for a search); with no optimizer at all it completes.
* Never worse than the plan: a refinement is flown at the next task change only
  when it scored lower than the plan on the same plants, and one that comes
  after its task started is dropped (its objectives kept: the task flew the
  plan it was scored against). A search's deadline assumes the loop may run at
  the simulator's pace, however slow it was measured when asked.
* Faults: the plan's contingency for the thruster is applied at the control
  step after its detection, in the run and before the first task; later tasks
  fly their contingencies; answers computed for the old health are dropped.
* The verdict: degraded above a task's tolerance or far above its
  configuration's test-set worst case, failed above max_task_rms; the exit
  statuses.
* A request lost with its optimizer is asked again with the deadline left.
"""

import copy
import dataclasses
import math

import numpy as np
import pytest
from conftest import REPO_ROOT
from plans import hand_plan

from auv_reconfig.core.faults import ThrusterFault, ThrusterHealth
from auv_reconfig.core.flight import fly_mission, interruptions
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.policy import (
    EXIT_STATUS,
    Answer,
    Apply,
    Ask,
    MissionPolicy,
    Observation,
    PolicySettings,
    mission_tasks,
)
from auv_reconfig.core.tasks import Transfer

SHORT = REPO_ROOT / 'config' / 'missions' / 'tidal_turbine_short.yaml'


@pytest.fixture(scope='module')
def mission():
    return load_mission(SHORT)


@pytest.fixture(scope='module')
def tasks(mission):
    return mission_tasks(mission, 20.0)


@pytest.fixture(scope='module')
def two(mission):
    """The first two tasks: enough for a change, a refinement and a later contingency."""
    return mission_tasks(mission, 20.0, 2)


@pytest.fixture(scope='module')
def good(mission):
    return mission.vehicle.configuration('vectored_hand')


@pytest.fixture(scope='module')
def flown(mission, tasks, good):
    """The short mission on a plan of the hand-picked vectored layout, no optimizer."""
    return fly_mission(mission.vehicle, tasks, hand_plan(mission, good), tolerances={})


def test_the_plan_flies_at_once_without_an_optimizer(flown, tasks):
    p = flown.policy
    assert p.verdict.verdict == 'complete', p.verdict
    assert [r.source for r in p.records] == ['plan'] * len(tasks)
    assert [r.config.name for r in p.records] == [f'plan_{t.name}' for t in tasks]
    assert all(r.metrics.steps == r.steps for r in p.records)
    # No task waits for a search: the servos, the controller's blend and the transfer.
    assert max(interruptions(flown)) <= 10.0, interruptions(flown)
    # Every refinement asked for found no optimizer and the plan flew.
    assert flown.asks and all(n[1] == 'warn' and 'flying the plan' in n[2]
                              for n in flown.notes if 'refinement' in n[2])


def _fake_refine(better_by, config, wall=0.1):
    """A refine callable answering ``config`` with objective ``1 - better_by`` vs 1."""
    def run(req):
        return Answer(True, config, 'fake', baseline_score=1.0,
                      refined_score=1.0 - better_by), wall
    return run


def test_a_refinement_flies_only_when_it_beats_the_plan(mission, two, good):
    plan = hand_plan(mission, good)
    other = good.renamed('candidate')
    won = fly_mission(mission.vehicle, two, plan, refine=_fake_refine(0.2, other),
                      tolerances={})
    assert [r.source for r in won.policy.records] == ['plan', 'refined']
    rec = won.policy.records[1]
    assert (rec.plan_score, rec.refined_score) == (1.0, 0.8)
    assert rec.config.name == 'candidate'
    lost = fly_mission(mission.vehicle, two, plan, refine=_fake_refine(-0.1, other),
                       tolerances={})
    assert [r.source for r in lost.policy.records] == ['plan'] * 2
    assert any('keeping the plan' in e.message for e in lost.policy.events)


def test_a_late_refinement_is_dropped(mission, two, good):
    # An answer after 200 s of wall at a real-time factor of 5: the task is over by then.
    f = fly_mission(mission.vehicle, two, hand_plan(mission, good),
                    refine=_fake_refine(0.5, good.renamed('late'), wall=200.0), tolerances={})
    assert [r.source for r in f.policy.records] == ['plan'] * 2
    assert f.policy.verdict.verdict == 'complete'


def test_a_late_refinement_still_reports_both_objectives(mission, two, good):
    # Asked at the transit's start (about 20 s of sim left), answered after 6 s of wall:
    # 30 s of sim at a real-time factor of 5, during the survey, which flies the plan.
    f = fly_mission(mission.vehicle, two, hand_plan(mission, good),
                    refine=_fake_refine(0.5, good.renamed('late'), wall=6.0), tolerances={})
    survey = f.policy.records[1]
    assert survey.source == 'plan'
    assert any(e.message.startswith('late: survey') for e in f.policy.events)
    # The plan flew, the configuration the refinement was asked to beat: both objectives
    # on the same plants are still the task's.
    assert (survey.plan_score, survey.refined_score) == (1.0, 0.5)


def _at_rest(policy, rtf):
    n = policy.vehicle.thrusters.n
    return Observation(0.0, policy.tasks[0].start_pose(), np.zeros(6), np.zeros(n),
                       np.zeros(n), np.zeros(n), wall=0.0, rtf=rtf)


@pytest.mark.parametrize('pace, measured, deadline', [
    (5.0, 2.0, 0.7 * 100 / 5.0),  # measured while slow: the loop may run at its pace
    (5.0, 6.0, 0.7 * 100 / 6.0),  # faster than the pace said: as measured
    (0.0, 4.0, 0.7 * 100 / 4.0),  # pace unknown: as measured
    (math.inf, 4.0, 0.7 * 100 / 4.0),  # as fast as possible: as measured
    (0.0, 2.0, 30.0),  # at most max_deadline
])
def test_a_search_deadline_assumes_the_loop_may_run_at_its_pace(mission, two, good, pace,
                                                                  measured, deadline):
    p = MissionPolicy(mission.vehicle, two, hand_plan(mission, good),
                      PolicySettings(real_time_factor=pace))
    p.step(_at_rest(p, measured))
    assert p.deadline_for(100.0) == pytest.approx(deadline)


def _applied_after(flight, thruster_index):
    """Control steps from each detection of ``thruster_index`` to the next Apply."""
    out = []
    for _t, k, i, _ in flight.detections:
        if i == thruster_index:
            later = [kk for _, kk, a in flight.applied if kk >= k]
            out.append(later[0] - k if later else None)
    return out


@pytest.mark.parametrize('thruster', ['stern_port', pytest.param('bow_vertical',
                                                                  marks=pytest.mark.slow)])
def test_a_dead_thruster_gets_its_contingency_at_the_next_step(mission, tasks, good, thruster):
    plan = hand_plan(mission, good, contingency=lambda t, thr, kind: good.renamed(
        f'{t}_{thr}_{kind}'))
    fault = ThrusterFault(thruster, 'dead', efficiency=0.0)
    # (A dead bow thruster takes the RSM's heave and pitch: judged here is the decision.)
    f = fly_mission(mission.vehicle, tasks, plan, PolicySettings(max_task_rms=50.0,
                                                                 abort_error=500.0),
                    faults=[('survey', 5.0, fault)], tolerances={})
    i = mission.vehicle.thrusters.names.index(thruster)
    assert _applied_after(f, i) == [0]  # applied in the detection's step: flies at the next
    names = [r.config.name for r in f.policy.records]
    assert names[0] == 'plan_transit'
    assert names[1] == f'plan_survey_{thruster}_dead'  # applied live, mid-task
    assert names[2] == f'plan_hub_hover_{thruster}_dead'  # later tasks fly theirs
    live = [a for _, _, a in f.applied if a.live]
    assert len(live) == 1 and live[0].source == 'contingency'
    assert f.policy.records[1].source == 'contingency'


def test_a_fault_before_the_first_task_is_handled_the_same_way(mission, tasks, good):
    plan = hand_plan(mission, good, contingency=lambda t, thr, kind: good.renamed(
        f'{t}_{thr}_{kind}'))
    policy = MissionPolicy(mission.vehicle, tasks, plan, PolicySettings())
    t = mission.vehicle.thrusters
    eta = np.r_[tasks[0].start_pose()[:3], 0, 0, 0]
    obs = Observation(0.0, eta, np.zeros(6), np.zeros(t.n), good.azimuth, good.elevation)
    policy.step(obs)
    assert policy.phase in ('apply', 'settle') and policy.record.t_start != policy.record.t_start
    health = ThrusterHealth.healthy(t.n).with_fault(0, ThrusterFault(t.names[0], 'dead', 0.0),
                                                    0.0, 0.0)
    actions = policy.fault(health, 0.05, 'stern_port: dead', 1)
    applied = [a for a in actions if isinstance(a, Apply)]
    assert len(applied) == 1 and applied[0].config.name == 'plan_transit_stern_port_dead'
    assert applied[0].source == 'contingency' and not applied[0].live
    assert policy.phase == 'apply' and policy.config.name == 'plan_transit_stern_port_dead'


def test_answers_for_the_old_health_are_dropped(mission, tasks, good):
    plan = hand_plan(mission, good)
    policy = MissionPolicy(mission.vehicle, tasks, plan, PolicySettings())
    t = mission.vehicle.thrusters
    start = tasks[0].start_pose()
    policy.step(Observation(0.0, start, np.zeros(6), np.zeros(t.n), good.azimuth,
                            good.elevation))
    req = dataclasses.replace(_request(policy, tasks), id=99)
    policy._inflight = req
    health = ThrusterHealth.healthy(t.n).with_fault(1, ThrusterFault(t.names[1], 'dead', 0.0),
                                                    0.0, 0.0)
    policy.fault(health, 1.0, 'dead')
    policy.answered(req, Answer(True, good.renamed('old'), '', 1.0, 0.5))
    assert 1 not in policy._ready
    assert 'dropped' in policy.events[-1].message


def _request(policy, tasks):
    from auv_reconfig.core.policy import Request

    return Request(1000, 'lookahead', 1, tasks[1], policy.plan.configuration(tasks[1].name),
                   policy.health, 10.0, 20.0, wall=100.0)


def test_a_request_lost_with_its_optimizer_is_asked_again_with_what_is_left(mission, tasks,
                                                                          good):
    policy = MissionPolicy(mission.vehicle, tasks, hand_plan(mission, good), PolicySettings())
    req = _request(policy, tasks)
    policy._inflight = req
    actions = policy.resend(wall=106.0)
    again = [a.request for a in actions if isinstance(a, Ask)]
    assert len(again) == 1 and again[0].id != req.id
    assert again[0].deadline == pytest.approx(4.0)
    assert again[0].task is req.task and again[0].baseline is req.baseline
    policy._inflight = req
    assert not [a for a in policy.resend(wall=109.8) if isinstance(a, Ask)]  # nothing left


def test_the_verdict(mission, tasks, good, flown):
    rms = [r.metrics.rms for r in flown.policy.records]
    judged = copy.deepcopy(flown.policy)
    for r in judged.records:
        r.tolerance = 0.5 * r.metrics.rms
    verdict, _, reasons = judged._verdict()
    assert verdict == 'degraded' and len(reasons) == 3 and 'tolerance' in reasons[0]
    # Above the degrade factor times its configuration's test-set worst case, tolerance or not.
    for r in judged.records:
        r.tolerance, r.reference_worst = math.nan, r.metrics.rms / 2.5
    verdict, _, reasons = judged._verdict()
    assert verdict == 'degraded'
    assert 'worst case of its configuration on the test set' in reasons[0]
    for r in judged.records:
        r.reference_worst = r.metrics.rms
    assert judged._verdict()[0] == 'complete'
    f = fly_mission(mission.vehicle, tasks, hand_plan(mission, good),
                    PolicySettings(max_task_rms=0.5 * min(rms)), tolerances={})
    assert f.policy.verdict.verdict == 'failed' and len(f.policy.records) == 1
    assert EXIT_STATUS == {'complete': 0, 'failed': 1, 'degraded': 3}


def test_task_count_beyond_the_mission_is_refused(mission):
    with pytest.raises(ValueError, match='task_count: the mission .* has 3 tasks, got 4'):
        mission_tasks(mission, 20.0, 4)


def test_the_transfer_between_tasks_is_smooth():
    tr = Transfer.between(2.0, [0, 0, 0, 0, 0, 0.1], [0.3, -0.4, 0.0, 0, 0, -0.1])
    p0, v0, a0 = tr.at(2.0)
    p1, v1, a1 = tr.at(tr.end)
    assert np.allclose(p0, [0, 0, 0, 0, 0, 0.1]) and np.allclose(v0, 0) and np.allclose(a0, 0)
    assert np.allclose(p1, [0.3, -0.4, 0, 0, 0, -0.1]) and np.allclose(v1, 0)
    # The peak acceleration is the limit it was sized for.
    ts = np.linspace(2.0, tr.end, 2001)
    peak = max(np.linalg.norm(tr.at(t)[2][:3]) for t in ts)
    assert peak == pytest.approx(0.1, rel=1e-3)
    assert math.isclose(tr.at(tr.end + 5.0)[0][0], 0.3)
