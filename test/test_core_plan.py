"""The mission plan (``core.plan``): what it is computed for, its file, and its checks.

What is tested and why
----------------------
* The shipped missions ship their plans, computed for them: the recorded
  fingerprints are those of the mission, vehicle and budget as they are now,
  and every task has its planned configuration and a contingency for every
  thruster (dead, and stuck where the thruster has a servo). The slow tier
  recomputes entries of the shipped plan and finds them bit for bit.
* A fingerprint moves with what a plan depends on (a task, the vehicle's
  model, the budget) and with nothing else (comments, the mission's faults).
* The file round-trips exactly (genomes are written as shortest round-trip
  floats), and every bad plan — for another mission, vehicle or budget, with
  thrusters that do not match, corrupt, cut short, without a contingency the
  mission needs — is refused in one line naming the file and the mismatch.
* The same inputs give the same plan bit for bit (in-process; the Dask runs
  on one and two workers are in test_system_plan.py).
"""

import dataclasses

import numpy as np
import pytest
import yaml
from conftest import REPO_ROOT
from plans import TINY, small_plan

from auv_reconfig.core.designs import test_set as held_out_plants
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plan import (
    CONTINGENCIES,
    PlanJob,
    check_plan,
    contingency_kinds,
    default_plan_path,
    fingerprints,
    load_plan,
    plan_document,
    problem,
    read_plan,
    solve,
    write_plan,
)
from auv_reconfig.core.schema import ConfigError

MISSIONS = REPO_ROOT / 'config' / 'missions'
SHIPPED = ['tidal_turbine.yaml', 'tidal_turbine_heavy.yaml', 'tidal_turbine_short.yaml']


@pytest.fixture(scope='module')
def tidal():
    return load_mission(MISSIONS / 'tidal_turbine.yaml')


@pytest.fixture(scope='module')
def shipped(tidal):
    return load_plan(default_plan_path(tidal), tidal)


@pytest.mark.parametrize('name', SHIPPED)
def test_every_shipped_mission_ships_its_plan(name):
    mission = load_mission(MISSIONS / name)
    path = default_plan_path(mission)
    assert path.parent == REPO_ROOT / 'config' / 'plans', path
    plan = load_plan(path, mission)  # the fingerprints of today's files: it would refuse
    assert plan.fingerprints == fingerprints(mission, mission.plan_budget)
    v = mission.vehicle
    assert set(plan.tasks) == {t.name for t in mission.tasks}
    want = {(t.name, thr, kind) for t in mission.tasks for thr in v.thrusters.names
            for kind in contingency_kinds(v, thr)}
    assert set(plan.contingencies) == want
    # The study's budget (auv-reconfig results' defaults) and the bring-up's flying rate.
    assert (plan.budget.population, plan.budget.generations, plan.budget.ensemble,
            plan.budget.restarts) == (64, 40, 8, 3)
    assert plan.flight_rate_hz == 50.0
    plants = held_out_plants(v, plan.budget.draws).size
    for entry in [*plan.tasks.values(), *plan.contingencies.values()]:
        assert entry.test['test_plants'] == plants


def test_the_heavy_has_no_stuck_contingency(tidal):
    heavy = load_mission(MISSIONS / 'tidal_turbine_heavy.yaml')
    assert all(contingency_kinds(heavy.vehicle, t) == ('dead',)
               for t in heavy.vehicle.thrusters.names)
    assert all(contingency_kinds(tidal.vehicle, t) == CONTINGENCIES
               for t in tidal.vehicle.thrusters.names)


def _mission_text():
    return (MISSIONS / 'tidal_turbine.yaml').read_text()


def _write(tmp_path, text, name='m.yaml'):
    path = tmp_path / name
    path.write_text(text.replace('vehicle: ../vehicles/rsm.yaml',
                                 f'vehicle: {REPO_ROOT / "config/vehicles/rsm.yaml"}'))
    return path


def test_fingerprints_move_with_what_a_plan_depends_on(tmp_path, tidal):
    base = fingerprints(tidal, tidal.plan_budget)
    same = load_mission(_write(tmp_path, '# a comment\n' + _mission_text().replace(
        'tolerance: 0.03', 'tolerance: 0.05')))
    assert fingerprints(same, same.plan_budget) == base  # comments, tolerances: not inputs
    moved = load_mission(_write(tmp_path, _mission_text().replace('speed: 0.7', 'speed: 0.6'),
                                'moved.yaml'))
    fp = fingerprints(moved, moved.plan_budget)
    assert fp['mission'] != base['mission'] and fp['vehicle'] == base['vehicle']
    heavier = dataclasses.replace(tidal, vehicle=dataclasses.replace(tidal.vehicle, m=61.0))
    fp = fingerprints(heavier, heavier.plan_budget)
    assert fp['vehicle'] != base['vehicle'] and fp['mission'] == base['mission']
    fp = fingerprints(tidal, dataclasses.replace(tidal.plan_budget, generations=41))
    assert fp['budget'] != base['budget'] and fp['key'] != base['key']
    slower = load_mission(_write(tmp_path, _mission_text().replace(
        'search_rate_hz: 20.0', 'search_rate_hz: 25.0'), 'slower.yaml'))
    assert fingerprints(slower, slower.plan_budget)['mission'] != base['mission']


def test_the_file_round_trips_exactly(tmp_path, tidal, shipped):
    out = tmp_path / 'again.yaml'
    write_plan(shipped, out)
    again = read_plan(out, tidal.vehicle)
    assert plan_document(again) == plan_document(shipped)
    for key, entry in shipped.contingencies.items():
        assert entry.genome == again.contingencies[key].genome
        assert np.array_equal(entry.config.ki, again.contingencies[key].config.ki)
    assert out.read_text().startswith('# Mission plan written by `auv-reconfig plan`')


def _doc(shipped):
    return yaml.safe_load(yaml.safe_dump(plan_document(shipped)))


def _bad(tmp_path, doc=None, text=None):
    path = tmp_path / 'bad.plan.yaml'
    path.write_text(text if text is not None else yaml.safe_dump(doc))
    return path


def _refused(path, mission, *words):
    with pytest.raises(ConfigError) as info:
        load_plan(path, mission)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and msg.startswith(str(path)), msg
    for w in words:
        assert w in msg, msg


def test_bad_plans_are_refused_in_one_line(tmp_path, tidal, shipped):
    doc = _doc(shipped)
    doc['vehicle'] = 'bluerov2_heavy'
    _refused(_bad(tmp_path, doc), tidal, 'vehicle', 'another vehicle')
    doc = _doc(shipped)
    doc['thrusters'] = ['a', 'b', 'c', 'd']
    _refused(_bad(tmp_path, doc), tidal, 'thrusters', 'do not match')
    doc = _doc(shipped)
    del doc['tasks']['survey']['contingencies']['bow_vertical']['stuck']
    _refused(_bad(tmp_path, doc), tidal, 'tasks.survey.contingencies.bow_vertical.stuck',
             'missing')
    doc = _doc(shipped)
    doc['tasks']['transit']['genome'] = doc['tasks']['transit']['genome'][:-1]
    _refused(_bad(tmp_path, doc), tidal, 'tasks.transit.genome')
    doc = _doc(shipped)
    doc['tasks']['transit']['genome'][0] = 9.0  # rad: outside the azimuth bounds
    _refused(_bad(tmp_path, doc), tidal, 'tasks.transit.genome', 'azimuth')
    doc = _doc(shipped)
    doc['format'] = 99
    _refused(_bad(tmp_path, doc), tidal, 'format', '99')
    doc = _doc(shipped)
    doc['fingerprints']['vehicle'] = '0' * 64
    _refused(_bad(tmp_path, doc), tidal, 'another vehicle model', 'auv-reconfig plan')
    doc = _doc(shipped)
    doc['fingerprints']['mission'] = '0' * 64
    doc['fingerprints']['budget'] = '0' * 64
    _refused(_bad(tmp_path, doc), tidal, 'another mission', 'another plan budget')
    text = default_plan_path(tidal).read_text()
    _refused(_bad(tmp_path, text=text[:len(text) // 2]), tidal)
    _refused(_bad(tmp_path, text='tasks: [1, 2\n'), tidal, 'not valid YAML')
    _refused(_bad(tmp_path, text='\x00\x01binary'), tidal, 'binary')
    short = load_mission(MISSIONS / 'tidal_turbine_short.yaml')
    _refused(default_plan_path(short), tidal, 'another mission')


def test_check_plan_names_a_missing_task(tidal, shipped):
    cut = dataclasses.replace(shipped, tasks={k: v for k, v in shipped.tasks.items()
                                              if k != 'hub_hover'})
    assert check_plan(cut, tidal, tidal.plan_budget) == "has no entry for task 'hub_hover'"


@pytest.mark.slow
def test_the_same_inputs_give_the_same_plan_bit_for_bit():
    short = load_mission(MISSIONS / 'tidal_turbine_short.yaml')
    short = dataclasses.replace(short, tasks=short.tasks[:2])
    _, first = small_plan(short, TINY)
    _, second = small_plan(short, TINY)
    assert plan_document(first) == plan_document(second)


@pytest.mark.slow
@pytest.mark.parametrize('kind', ['plan', 'stuck'])
def test_entries_of_the_shipped_plan_are_what_plan_computes(tidal, shipped, kind):
    """One search of each stage, recomputed here, equals the shipped file bit for bit."""
    task = 'hub_hover'
    if kind == 'plan':
        entry = shipped.entry(task)
        job = PlanJob(task, 'plan', restart=entry.restart)
        p = problem(tidal, shipped.budget, job, shipped.flight_rate_hz)
    else:
        entry = shipped.entry(task, 'stern_vertical', 'stuck')
        job = PlanJob(task, 'stuck', 'stern_vertical', entry.restart)
        p = problem(tidal, shipped.budget, job, shipped.flight_rate_hz,
                    shipped.configuration(task))
    got = solve(p)
    assert tuple(got['genome']) == entry.genome
    assert got['test'] == entry.test
