"""``make mission`` as a newcomer types it: the shipped mission flies what the study promises.

The README's two mission commands, run exactly as written in a fresh shell at the
repository root (``make`` sets up, a no-op once set up, then flies the whole
three-task mission across the node processes at 50 Hz and a real-time factor of
5, recorded), on the plan the mission ships:

* ``make mission``: the first task starts within 10 s of sim time of the mission
  start, every later one within 6 s of the previous task's end (nothing waits
  for a search); every task tracks within 1.5 cm RMS; no control step is
  missed; the verdict is complete (exit status 0); results.json says per task
  which configuration flew (planned or refined) and, for every task after the
  first (each refined while the one before flew), the plan's and the
  refinement's objectives on the same plants;
* ``make mission PERTURB=seed=3`` (a truth plant unlike the model): every task
  within 3 cm, not degraded.

The run folder each made under ``runs/`` is removed afterwards.
"""

import re
import shutil
from pathlib import Path

import pytest
import readme

pytestmark = [pytest.mark.system, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent


def _folder(proc):
    found = re.search(r'run folder (\S+)', proc.stdout)
    return proc, Path(found.group(1)) if found else None


def _check(proc, run_dir, rms_limit):
    import json

    assert run_dir is not None and run_dir.is_dir(), proc.stdout + proc.stderr
    results = json.loads((run_dir / 'results.json').read_text())
    loop = json.loads((run_dir / 'loop_stats.json').read_text())
    tasks = results['tasks']
    report = '; '.join(f"{t['name']} {t['source']} rms {100 * t['rms']:.2f} cm start "
                       f"{t['reconfiguration_sim']:.2f} s" for t in tasks)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert results['verdict'] == 'complete', (results['message'], report)
    assert [t['name'] for t in tasks] == ['transit', 'survey', 'hub_hover']
    assert all(t['completed'] for t in tasks), report
    assert tasks[0]['reconfiguration_sim'] <= 10.0, report
    for t in tasks[1:]:
        assert t['reconfiguration_sim'] <= 6.0, report
    for t in tasks:
        assert t['rms'] <= rms_limit, report
        assert t['source'] in ('plan', 'refined'), report
    for t in tasks[1:]:  # each was refined while the previous task flew (or kept the plan)
        assert t['plan_score'] is not None and t['refined_score'] is not None, t
        if t['source'] == 'refined':
            assert t['refined_score'] < t['plan_score'], t
    assert loop['missed_steps'] == 0, loop
    summary = json.loads((run_dir / 'summary.json').read_text())
    lost = {k: v for k, v in summary['messages'].items() if v['recorded'] < v['published']}
    assert not lost, lost
    return report


def test_make_mission_flies_the_plan(ros_env):
    proc, run_dir = _folder(readme.run('make mission', REPO, ros_env, timeout=1500))
    try:
        print(_check(proc, run_dir, 0.015))
    finally:
        if run_dir is not None:
            shutil.rmtree(run_dir, ignore_errors=True)


def test_make_mission_on_a_plant_unlike_the_model(ros_env):
    proc, run_dir = _folder(readme.run('make mission PERTURB=seed=3', REPO, ros_env,
                                       timeout=1500))
    try:
        print(_check(proc, run_dir, 0.03))
    finally:
        if run_dir is not None:
            shutil.rmtree(run_dir, ignore_errors=True)
