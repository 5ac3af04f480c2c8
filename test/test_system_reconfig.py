"""Flying the plan, refining it, and thruster faults, across the real processes.

The bring-up (``auv-reconfig mission``) flies the short three-task mission with
tasks of 15-16 s at 50 Hz and a real-time factor of 2, recorded, on its plan:

* healthy: every task starts with its planned configuration (or a refinement
  that beat it on the same plants) without waiting for a search: the first
  within 10 s of sim time of the mission start, every later one within 8 s of
  the previous task's end (servo slew, blended gains, the tracking point moved
  to the start; the shipped mission's plan: 6 s, test_system_make_mission); no
  control step is missed; no thruster is ever declared failed, and
  ``/diagnostics`` says so;
* a thruster dying 4 s into the survey, on the BlueROV2 Heavy (eight
  thrusters: one can be lost) and on the RSM (four: the mission cannot hold
  its tolerances without one, and says so): the allocator declares it within
  10 control steps, the supervisor applies the plan's contingency for it within
  one control step of the detection, the later task flies its contingency, and
  fault, detection and contingency are in the bag and the report.
"""

import math

import pytest
from system_run import LONGER, finish, leftovers, start
from test_plant_loop import write_short_mission

from auv_reconfig.recording.reader import BagReader

pytestmark = [pytest.mark.system, pytest.mark.slow]

DETECTION_STEPS = 10  # the allocator's fault detector declares a dead thruster within this


def _fly(tmp_path, ros_env, procs, *extra, vehicle='rsm', ok=(0,)):
    mission = write_short_mission(tmp_path, **LONGER, **{'rsm.yaml': f'{vehicle}.yaml'})
    out = tmp_path / 'runs'
    proc = start(mission, out, ros_env, *extra)
    procs.append(proc)
    run = finish(proc, out)
    assert run.returncode in ok, run.stdout
    assert not leftovers(run.run_dir), 'a node process outlived the bring-up'
    return run


def _stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _level(status):
    level = status.level
    return int.from_bytes(level, 'little') if isinstance(level, bytes) else int(level)


def _diagnostics(bag):
    """[(sim t, {thruster: (level, message)})] of the allocator's /diagnostics in ``bag``."""
    return [(_stamp(msg), {s.hardware_id: (_level(s), s.message) for s in msg.status
                           if ': thruster ' in s.name})
            for _, msg in bag.decoded(['/diagnostics'])]


def test_the_plan_flies_at_once_and_nothing_is_declared(tmp_path, ros_env, procs):
    run = _fly(tmp_path, ros_env, procs, ok=(0, 3))
    results, loop = run.json('results.json'), run.json('loop_stats.json')
    tasks = results['tasks']
    assert [t['name'] for t in tasks] == ['transit', 'survey', 'hover']
    assert all(t['completed'] and t['applied'] for t in tasks), tasks
    assert tasks[0]['source'] == 'plan'
    assert all(t['source'] in ('plan', 'refined') for t in tasks[1:]), tasks
    assert tasks[0]['reconfiguration_sim'] <= 10.0, tasks[0]
    for t in tasks[1:]:
        # Task end -> next task flying: no search waited for. (The shipped mission's plan
        # changes within 6 s, test_system_make_mission; this test plan's coarser
        # configurations move their tracking points further and settle slower.)
        assert t['reconfiguration_sim'] <= 8.0, (t['name'], t['reconfiguration_sim'])
    # Every refinement asked for was answered with both objectives on the same plants.
    asked = [e for e in results['reconfigurations'] if e['trigger'] == 'look_ahead']
    assert [e['task'] for e in asked] == ['survey', 'hover'], asked
    for e in asked:
        assert e['success'], e['message']
        assert e['baseline_score'] is not None and e['refined_score'] is not None, e
    for t in tasks[1:]:
        if t['source'] == 'refined':
            assert t['refined_score'] < t['plan_score'], t
    assert loop['missed_steps'] == 0, loop
    # Healthy run: nothing declared, by the supervisor's record or on /diagnostics.
    assert results['faults'] == []
    assert all(v['efficiency'] == 1.0 and not v['stuck'] for v in results['health'].values())
    with BagReader(run.run_dir / 'bag') as bag:
        diags = _diagnostics(bag)
        assert len(diags) >= 10
        assert all(level == 0 for _, d in diags for level, _ in d.values())
        assert set(diags[-1][1]) == {'stern_port', 'stern_starboard', 'bow_vertical',
                                     'stern_vertical'}
        assert '/auv/faults' not in bag.topics or bag.topics['/auv/faults'].count == 0
        recon = [m for _, m in bag.decoded(['/auv/reconfiguration'])]
        assert {m.source for m in recon if m.trigger == 'task_change'} <= {'plan', 'refined'}
    summary = run.json('summary.json')
    assert summary['verdict'] == results['verdict']
    assert 'decisions' in run.stdout and 'plan J' in run.stdout


@pytest.mark.parametrize('vehicle,thruster', [('bluerov2_heavy', 't1'),
                                              ('rsm', 'stern_vertical')])
def test_a_dead_thruster_gets_the_plans_contingency_within_a_step(tmp_path, ros_env, procs,
                                                                  vehicle, thruster):
    # The RSM has four thrusters for six degrees of freedom: without one it cannot hold
    # its tolerances (results/fault_recovery.md shows how far it gets): degraded, or failed.
    run = _fly(tmp_path, ros_env, procs, '--fault', f'{thruster}@survey:4', vehicle=vehicle,
               ok=(0, 1, 3))
    results = run.json('results.json')
    tasks = results['tasks']
    events = {e['event']: e for e in results['faults']}
    assert set(events) >= {'injected', 'detected'}, results['faults']
    assert thruster in events['detected']['fault']
    dt = tasks[1]['dt']
    delay = events['detected']['t'] - events['injected']['t']
    assert 0 < delay <= DETECTION_STEPS * dt + 1e-9, delay
    # The contingency goes out within one control step of the detection (measured from
    # the detection's stamp to the step at which the supervisor applied it).
    assert events['detected']['steps_to_apply'] <= 1, events['detected']
    assert results['health'][thruster]['efficiency'] == 0.0
    (fault,) = [e for e in results['reconfigurations'] if e['trigger'] == 'fault'
                and e['source'] == 'contingency']
    assert fault['task'] == 'survey' and fault['applied'], fault
    assert fault['config']['name'] == f'plan_survey_{thruster}_dead'
    assert fault['steps_to_apply'] <= 1
    assert tasks[1]['source'] in ('contingency', 'refined')
    if len(tasks) == 3:  # the later task flies its own contingency (or its refinement)
        assert tasks[2]['source'] in ('contingency', 'refined'), tasks[2]
        assert tasks[2]['config']['name'] in (f'plan_hover_{thruster}_dead', 'hover_refined')
    if vehicle == 'bluerov2_heavy':
        assert run.returncode in (0, 3) and all(t['completed'] for t in tasks), tasks
        for t in tasks[1:]:
            assert t['rms'] < 0.05, (t['name'], t['rms'])
    with BagReader(run.run_dir / 'bag') as bag:
        faults = [m for _, m in bag.decoded(['/auv/faults'])]
        assert [(f.thruster, f.source) for f in faults][:2] == [(thruster, 'injected'),
                                                                 (thruster, 'detected')]
        assert 0 < faults[1].detection_steps <= DETECTION_STEPS
        diags = _diagnostics(bag)
        t_detect = events['detected']['t']
        before = [d for t, d in diags if t < events['injected']['t']]
        after = [d for t, d in diags if t > t_detect + 0.5]
        assert before and after
        assert all(d[thruster][0] == 0 for d in before)
        assert all(d[thruster][0] == 2 for d in after)  # ERROR: dead
        recon = [m for _, m in bag.decoded(['/auv/reconfiguration'])]
        (m,) = [m for m in recon if m.trigger == 'fault' and m.source == 'contingency']
        assert m.steps_to_apply <= 1 and m.new_config.name == f'plan_survey_{thruster}_dead'
    report = (run.run_dir / 'report.md').read_text()
    assert 'contingency' in report and thruster in report, report
    assert math.isfinite(fault['t_flying'])
