"""Soak (slow tier, ~4 min): missions with scheduled and hand-made faults beside a user's calls.

Real processes over DDS (loopback), through ``auv-reconfig mission``. Each of
``SOAK_MISSIONS`` missions flies the short three-task mission with

* a fault the mission schedules (``--fault``: a stern thruster at half thrust
  3 s into the survey),
* a fault injected by hand during the transit (``outside_client.py``: the bow
  vertical dead, through ``/auv/simulator/inject_fault``),
* another client calling ``/auv/optimizer/reconfigure`` again and again with a
  pause between calls, so that the supervisor's own requests (refinements at the
  task changes and after each fault) often find the optimizer searching for it
  (and preempt that search).

The supervisor used to die here with ``Fatal Python error: Segmentation fault`` in
``spin_once`` (3 of 4 missions): a look-ahead answered after one refused made a done
callback raise, which rclpy 7.1.6's EventsExecutor turns into SIGSEGV (see
``test_nodes_executor.py``). Required now: 0 crashes in ``SOAK_MISSIONS`` missions —
every mission ends the way a mission ends (0 complete, 1 failed, 3 degraded: two
broken thrusters may well fail or degrade the tracking), with its results written, no
node dead, and no segmentation fault, fatal error or traceback in any log. Over the
soak the supervisor must have asked for refinements and met a busy optimizer (a
preemption in the optimizer's log), and both faults must have been detected.
"""

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from system_run import finish, leftovers, start
from test_plant_loop import write_short_mission

pytestmark = [pytest.mark.system, pytest.mark.slow]

SOAK_MISSIONS = 4
CLIENT = Path(__file__).resolve().parent / 'outside_client.py'
CRASH_MARKS = ('Segmentation fault', 'Fatal Python error', 'Traceback')


def _fly_one(directory, env, procs):
    """One soak mission: (Run, the outside client's output)."""
    mission = write_short_mission(directory)
    out = directory / 'runs'
    proc = start(mission, out, env, '--no-record', '--fault',
                 'stern_port=efficiency:0.5@survey:3', rtf='4')
    procs.append(proc)
    client_log = directory / 'client.log'
    with client_log.open('w') as log:
        client = subprocess.Popen(
            [sys.executable, str(CLIENT), '--mission', str(mission), '--busy',
             '--population', '64', '--deadline', '2', '--pause', '2.5',
             '--inject', 'bow_vertical=dead@transit:4'],
            env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            run = finish(proc, out)
        finally:
            client.send_signal(signal.SIGINT)
            try:
                client.wait(timeout=20)
            except subprocess.TimeoutExpired:
                client.kill()
                client.wait(timeout=10)
    return run, client_log.read_text()


@pytest.mark.timeout(SOAK_MISSIONS * 240)
def test_no_crash_in_a_soak_of_missions_with_faults_and_a_busy_optimizer(tmp_path, ros_env,
                                                                        procs):
    # The outside client speaks on the test's domain: the bring-up is pinned to it.
    ros_env = {**ros_env, 'AUV_RECONFIG_DOMAIN_ID': ros_env['ROS_DOMAIN_ID']}
    supervisor_logs, optimizer_logs = [], []
    for i in range(SOAK_MISSIONS):
        directory = tmp_path / f'mission_{i}'
        directory.mkdir()
        run, client = _fly_one(directory, ros_env, procs)
        what = f'mission {i + 1} of {SOAK_MISSIONS}'
        assert run.run_dir is not None, (what, run.stdout)
        crashed = {log.stem: mark for log in (run.run_dir / 'logs').glob('*.log')
                   for mark in CRASH_MARKS if mark in log.read_text(errors='replace')}
        assert not crashed, (what, crashed, run.stdout)
        assert run.returncode in (0, 1, 3), (what, run.stdout)
        assert 'exited with status -' not in run.stdout, (what, run.stdout)
        events = [(e['node'], e['event']) for e in run.json('summary.json')['node_events']]
        assert not [e for e in events if e[1] == 'died'], (what, events)
        results = run.json('results.json')
        assert results['exit_code'] == run.returncode, what
        assert 'injected bow_vertical dead' in client, (what, client)
        assert 'success=True' in client, (what, client)  # the user's calls were answered
        supervisor_logs.append(run.log('supervisor'))
        optimizer_logs.append(run.log('optimizer'))
        assert 'thruster health changed' in supervisor_logs[-1], what
        assert not leftovers(run.run_dir), what
    assert 'asking for a refinement of' in '\n'.join(supervisor_logs)
    assert 'preempts the search for' in '\n'.join(optimizer_logs)
