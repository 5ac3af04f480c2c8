"""The whole suite as real processes over DDS (loopback): a short three-task mission.

``auv-reconfig mission`` starts optimizer, simulator, controller, allocator and
supervisor from install/lib/auv_reconfig at 50 Hz control, as fast as the loop
closes, on the short mission of ``test_plant_loop``. Asserted: every task
completed flying its plan (or a refinement that beat it) and the configuration was
applied (measured thruster angles reached the new targets); the per-task RMS of the distributed
run is within 10 % of the in-process rollout of the same configuration from
the same initial state (and equal, to rounding, to the core.plant loop started
with the same thrusts too: the lockstep loop loses nothing); no control step
missed; each node's CPU per control step measured and printed; and no process
is left. The same with the loop's four nodes composed in one process
(``--composed``): the same nodes, the same figures.
"""

import json
import time
from pathlib import Path

import numpy as np
import pytest
from system_run import finish, leftovers, start
from test_plant_loop import write_short_mission

from auv_reconfig.core.configuration import config_from_dict
from auv_reconfig.core.flight import refly
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plant import fly_task
from auv_reconfig.core.policy import mission_tasks

pytestmark = [pytest.mark.system, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_short_mission_across_processes(tmp_path, ros_env, procs, composed):
    mission_path = write_short_mission(tmp_path)
    out = tmp_path / 'runs'
    t0 = time.monotonic()
    procs.append(start(mission_path, out, ros_env, '--no-record',
                       *(['--composed'] if composed else []), rtf='0'))
    run = finish(procs[-1], out)
    wall = time.monotonic() - t0
    assert run.returncode == 0, run.stdout
    run_dir, stdout = run.run_dir, run.stdout
    assert not leftovers(run_dir), 'a node process outlived the bring-up'

    results = json.loads((run_dir / 'results.json').read_text())
    loop = json.loads((run_dir / 'loop_stats.json').read_text())
    mission = load_mission(mission_path)
    tasks = mission_tasks(mission, 50.0)
    assert [t['name'] for t in results['tasks']] == [t.name for t in tasks]
    report = []
    for rec, task in zip(results['tasks'], tasks, strict=True):
        assert rec['completed'] and rec['steps_done'] == task.steps, rec['name']
        assert rec['applied'] and rec['source'] in ('plan', 'refined'), rec['message']
        assert rec['angle_error_deg'] <= 0.5  # the servos reached the new angles
        config = config_from_dict(rec['config'])
        w0 = np.array(rec['w0']) if rec['w0'] is not None else None
        same = refly(mission.vehicle, task, config, rec['x0'], w0, None, rec['current'])
        ratio = rec['rms'] / same.rms[0]
        report.append(f"{task.name}: ROS {rec['rms']:.5f} m, in-process {same.rms[0]:.5f} m")
        assert abs(ratio - 1.0) <= 0.10, report
        # Stronger: started from the very same state, thrusts included, the node chain is
        # the in-process loop of core.plant step for step (lockstep, no lost step).
        _, metrics = fly_task(mission.vehicle, task, config, np.array(rec['x0']),
                              np.array(rec['thrust0']), w0=w0, estimate=rec['current'])
        exact = metrics.rms
        assert rec['rms'] == pytest.approx(exact, rel=1e-4), report
    assert loop['missed_steps'] == 0, loop
    # A floor far below the ~6-7 measured here (>= 5 is the target), to catch a collapse of
    # the loop's speed without failing on a busy machine.
    assert loop['rtf'] >= 2.0, loop
    assert loop['steps'] > sum(t.steps for t in tasks)
    # Each node's CPU per control step over the loop (the bring-up's meter), in the summary.
    cpu = loop['cpu_ms_per_step']
    loop_nodes = ('loop',) if composed else ('simulator', 'controller', 'allocator',
                                             'supervisor')
    assert sorted(f.stem for f in (run_dir / 'logs').glob('*.log')) == sorted(
        (*loop_nodes, 'optimizer'))
    # Every node counted what it published, in its own process or in the composed one.
    assert sorted(f.stem for f in (run_dir / 'counts').glob('*.json')) == sorted(
        ('simulator', 'controller', 'allocator', 'supervisor', 'optimizer'))
    assert set(cpu) == {*loop_nodes, 'optimizer', 'loop_total'}, cpu
    assert all(0.0 < cpu[n] < 100.0 for n in loop_nodes), cpu
    assert cpu['loop_total'] == pytest.approx(sum(cpu[n] for n in loop_nodes))
    assert f"CPU {cpu['loop_total']:.2f} ms per step (" in stdout
    print('\n'.join(report), f"\nloop {loop['period']}, rtf {loop['rtf']:.2f}, wall {wall:.1f} s")
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert [r['name'] for r in summary['tasks']] == [t.name for t in tasks]
    assert 'control loop:' in stdout and 'fixed cm' in stdout
