"""Running ``auv-reconfig mission`` as a user would, for the system tests.

Each run gets its own output folder, whose path appears on every child's
command line: ``leftovers(folder)`` finding nothing afterwards means no node
process outlived the bring-up.
"""

import json
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

# The short mission of test_plant_loop with tasks of 15-16 s, long enough for a
# look-ahead answer at a real-time factor of 2 (the survey's start is the transit's goal).
LONGER = {'start: [0.0, 0.0, 3.0]': 'start: [-3.0, 0.0, 3.0]',
          'speed: 0.3\n    current: [0.05': 'speed: 0.2\n    current: [0.05',
          'duration: 9.0': 'duration: 15.0'}


def leftovers(marker):
    """PIDs of processes whose command line mentions ``marker``."""
    out = subprocess.run(['pgrep', '-f', str(marker)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split() if int(p) != os.getpid()]


@dataclass
class Run:
    """A finished bring-up: exit status, its output and the run folder's files."""

    returncode: int
    stdout: str
    run_dir: Path

    def json(self, name):
        """A JSON file of the run folder."""
        return json.loads((self.run_dir / name).read_text())

    def log(self, node):
        """A node's log."""
        return (self.run_dir / 'logs' / f'{node}.log').read_text()


def start(mission, out, env, *extra, rtf='2'):
    """Start the bring-up on ``mission`` into ``out`` (in its own process group)."""
    argv = [sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--mission', str(mission),
            '--real-time-factor', rtf, '--control-rate', '50', '--output', str(out),
            '--quiet', '--timeout', '270', *extra]
    return subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def finish(proc, out, timeout=280):
    """Wait for the bring-up ``proc`` started into ``out``; its Run."""
    stdout, _ = proc.communicate(timeout=timeout)
    dirs = sorted(Path(out).iterdir()) if Path(out).is_dir() else []
    return Run(proc.returncode, stdout, dirs[-1] if dirs else None)


def stop(proc):
    """Whatever happened, no bring-up group survives the test."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
