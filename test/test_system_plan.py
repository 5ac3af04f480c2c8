"""``auv-reconfig plan`` on a local Dask cluster: one worker or two, the same plan bit for bit.

* The short test mission at a small plan budget, computed by the command on one
  and on two workers: the two files are equal byte for byte, and a second run
  with everything unchanged computes nothing.
* The README's forms as written, through the installed PATH script in a fresh
  shell: ``auv-reconfig plan --check`` says the shipped plan is up to date, and
  ``auv-reconfig plan --mission config/missions/tidal_turbine_short.yaml
  --workers 2`` reuses the shipped short plan (nothing computed).
"""

import subprocess
import sys
from pathlib import Path

import pytest
import readme
from test_plant_loop import write_short_mission

pytestmark = [pytest.mark.system, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent


def _plan(*args, env):
    return subprocess.run([sys.executable, '-m', 'auv_reconfig.app.cli', 'plan', *map(str, args),
                           '--no-progress'], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=1800)


def test_one_worker_and_two_give_the_same_plan(tmp_path, ros_env):
    mission = write_short_mission(tmp_path, plan=False)
    one = _plan('--mission', mission, '--workers', 1, '--output', tmp_path / 'one.yaml',
                env=ros_env)
    assert one.returncode == 0, one.stdout + one.stderr
    two = _plan('--mission', mission, '--workers', 2, '--output', tmp_path / 'two.yaml',
                env=ros_env)
    assert two.returncode == 0, two.stdout + two.stderr
    assert (tmp_path / 'one.yaml').read_bytes() == (tmp_path / 'two.yaml').read_bytes()
    assert 'wrote' in two.stdout and 'contingencies' in two.stdout
    again = _plan('--mission', mission, '--workers', 2, '--output', tmp_path / 'two.yaml',
                  env=ros_env)
    assert again.returncode == 0 and 'up to date' in again.stdout, again.stdout
    check = _plan('--mission', mission, '--output', tmp_path / 'two.yaml', '--check',
                  env=ros_env)
    assert check.returncode == 0, check.stderr
    (tmp_path / 'two.yaml').write_text('format: 2\n')
    stale = _plan('--mission', mission, '--output', tmp_path / 'two.yaml', '--check',
                  env=ros_env)
    assert stale.returncode == 2 and len(stale.stderr.strip().splitlines()) == 1, stale.stderr


def test_readme_plan_commands_run_as_written(tmp_path, ros_env):
    work = readme.workdir(tmp_path)
    check = readme.run('auv-reconfig plan --check', work, ros_env)
    assert check.returncode == 0, check.stdout + check.stderr
    assert 'up to date for mission tidal_turbine' in check.stdout
    short = readme.run('auv-reconfig plan --mission config/missions/tidal_turbine_short.yaml '
                       '--workers 2', work, ros_env)
    assert short.returncode == 0, short.stdout + short.stderr
    assert 'up to date' in short.stdout and 'nothing computed' in short.stdout


def test_make_plan_reuses_the_shipped_plan(ros_env):
    proc = readme.run('make plan', REPO, ros_env, timeout=1200)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'up to date (mission, vehicle and budget unchanged); nothing computed' in proc.stdout
