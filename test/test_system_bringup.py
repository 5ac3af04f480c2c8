"""The bring-up shuts everything down, leaving no process, when a node dies or it is told to.

Real processes over DDS (loopback). Each run gets its own output folder, whose
path appears on every child's command line: ``pgrep -f <folder>`` finding
nothing afterwards means no orphan was left.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_plant_loop import write_short_mission

pytestmark = [pytest.mark.system, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent


def _pids(marker):
    out = subprocess.run(['pgrep', '-f', marker], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


@pytest.fixture
def started():
    procs = []
    yield procs
    for p in procs:  # whatever happened, no bring-up group survives the test
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=10)


def _start(tmp_path, ros_env, started):
    out = tmp_path / 'runs'
    argv = [sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--mission',
            str(write_short_mission(tmp_path)), '--real-time-factor', '1', '--output',
            str(out), '--no-record', '--quiet']
    proc = subprocess.Popen(argv, env=ros_env, cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    started.append(proc)
    end = time.monotonic() + 120
    while time.monotonic() < end:
        logs = list(out.glob('*/logs/simulator.log'))
        if logs and 'control loop closed' in logs[0].read_text():
            return proc, logs[0].resolve().parent.parent  # runs/latest is a link to it
        assert proc.poll() is None, proc.stdout.read()
        time.sleep(0.2)
    raise AssertionError('the loop did not close')


def test_a_dying_node_stops_everything(tmp_path, ros_env, started):
    proc, run_dir = _start(tmp_path, ros_env, started)
    (controller,) = [p for p in _pids(str(run_dir)) if 'controller' in
                     Path(f'/proc/{p}/cmdline').read_text()]
    os.kill(controller, signal.SIGKILL)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert 'controller died' in out
    assert _pids(str(run_dir)) == []


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_everything(tmp_path, ros_env, started, sig):
    proc, run_dir = _start(tmp_path, ros_env, started)
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, out
    assert 'stopping every node' in out
    assert _pids(str(run_dir)) == []
    # No results from an interrupted supervisor, but the run's summary is kept: the loop's
    # figures and what happened to each node, with no tasks and no verdict.
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['verdict'] is None and summary['tasks'] == [], summary
    assert summary['loop']['steps'] > 0 and 'node_events' in summary
