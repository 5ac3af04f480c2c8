"""Reconfiguration without stopping, and thruster faults, across the real processes.

The bring-up (``auv-reconfig mission``) flies the short three-task mission with
tasks of 15-16 s at 50 Hz and a real-time factor of 2, recorded:

* healthy, with look-ahead: every task change after the first takes the
  answer computed while the previous task flew, and flies the next task
  within 6 s of sim time (servo slew and settle); no control step is missed;
  no thruster is ever declared failed, and ``/diagnostics`` says so;
* on the BlueROV2 Heavy (eight thrusters: one can be lost), with ``t1`` dying
  4 s into the survey: the allocator declares it
  within 10 control steps, flies without it, the supervisor re-optimises the
  rest of the survey over the healthy thrusters and applies the answer live,
  and the mission completes; fault, detection and recovery are in the bag.
"""

import math

import pytest
from system_run import LONGER, finish, leftovers, start
from test_plant_loop import write_short_mission

from auv_reconfig.recording.reader import BagReader

pytestmark = [pytest.mark.system, pytest.mark.slow]

DETECTION_STEPS = 10  # the allocator's fault detector declares a dead thruster within this


def _fly(tmp_path, ros_env, procs, *extra, vehicle='rsm'):
    mission = write_short_mission(tmp_path, **LONGER, **{'rsm.yaml': f'{vehicle}.yaml'})
    out = tmp_path / 'runs'
    proc = start(mission, out, ros_env, *extra)
    procs.append(proc)
    run = finish(proc, out)
    assert run.returncode == 0, run.stdout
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


def test_lookahead_mission_changes_task_within_seconds_and_declares_nothing(
        tmp_path, ros_env, procs):
    run = _fly(tmp_path, ros_env, procs)
    results, loop = run.json('results.json'), run.json('loop_stats.json')
    tasks = results['tasks']
    assert [t['name'] for t in tasks] == ['transit', 'survey', 'hover']
    assert all(t['completed'] and t['success'] and t['applied'] for t in tasks), tasks
    assert tasks[0]['trigger'] == 'task_change'  # the first task holds and asks
    for t in tasks[1:]:
        assert t['trigger'] == 'look_ahead', t['message']
        # Task end -> next task flying: servo slew and settle only.
        assert t['reconfiguration_sim'] <= 6.0, (t['name'], t['reconfiguration_sim'])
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
    summary = run.json('summary.json')
    assert [r['trigger'] for r in summary['tasks']] == ['task_change', 'look_ahead',
                                                        'look_ahead']
    assert 'generations' in run.stdout and 'interruption s' in run.stdout


def test_dead_thruster_is_detected_reallocated_and_reoptimised(tmp_path, ros_env, procs):
    # The RSM has four thrusters for six degrees of freedom: without one it cannot hold
    # every task (results/fault_recovery.md shows how far it gets); the Heavy can.
    run = _fly(tmp_path, ros_env, procs, '--fault', 't1@survey:4', vehicle='bluerov2_heavy')
    results = run.json('results.json')
    tasks = results['tasks']
    assert all(t['completed'] for t in tasks), tasks
    events = {e['event']: e for e in results['faults']}
    assert set(events) >= {'injected', 'detected'}, results['faults']
    assert 't1' in events['detected']['fault']
    dt = tasks[1]['dt']
    delay = events['detected']['t'] - events['injected']['t']
    assert 0 < delay <= DETECTION_STEPS * dt + 1e-9, delay
    assert results['health']['t1']['efficiency'] == 0.0
    (reopt,) = [e for e in results['reconfigurations'] if e['trigger'] == 'fault']
    assert reopt['task'] == 'survey' and reopt['success'] and reopt['applied'], reopt
    assert reopt['t_flying'] <= tasks[1]['t_end'] and reopt['t_flying'] > events['detected']['t']
    for t in tasks[1:]:
        assert t['rms'] < 0.05, (t['name'], t['rms'])
    # The task after the fault takes a look-ahead answer computed for the new health.
    hover = [e for e in results['reconfigurations'] if e['task'] == 'hover' and e['applied']]
    assert hover and hover[-1]['t_request'] > events['detected']['t'], hover
    with BagReader(run.run_dir / 'bag') as bag:
        faults = [m for _, m in bag.decoded(['/auv/faults'])]
        assert [(f.thruster, f.source) for f in faults][:2] == [('t1', 'injected'),
                                                                 ('t1', 'detected')]
        assert 0 < faults[1].detection_steps <= DETECTION_STEPS
        diags = _diagnostics(bag)
        t_detect = events['detected']['t']
        before = [d for t, d in diags if t < events['injected']['t']]
        after = [d for t, d in diags if t > t_detect + 0.5]
        assert before and after
        assert all(d['t1'][0] == 0 for d in before)
        assert all(d['t1'][0] == 2 for d in after)  # ERROR: dead
        assert all(d['t2'][0] == 0 for d in after)
        recon = [m for _, m in bag.decoded(['/auv/reconfiguration'])]
        assert any(m.trigger == 'fault' for m in recon)
    assert math.isfinite(reopt['latency'])
