"""The README's offline commands and its one-task missions, run exactly as written.

Each in a fresh shell after ``source tools/env.sh``, in a folder of the test's own
whose ``config`` is the repository's (``readme.run``): what they write (the
optimised configurations, ``runs/``) stays there. Asserted for each: exit status
0, no traceback, and the output a user would look for.
"""

import pytest
import readme

pytestmark = [pytest.mark.system, pytest.mark.slow]


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    return readme.workdir(tmp_path_factory.mktemp('readme'))


def _ok(proc, *words):
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert 'Traceback' not in out, out[-4000:]
    for w in words:
        assert w in out, (w, out[-4000:])
    return out


def test_optimize_and_simulate(work, ros_env):
    _ok(readme.run('auv-reconfig optimize --mission config/missions/tidal_turbine.yaml '
                   '--task survey', work, ros_env), 'Pareto front')
    assert (work / 'configurations' / 'rsm_survey.yaml').is_file()
    _ok(readme.run('auv-reconfig optimize --mission config/missions/tidal_turbine.yaml '
                   '--task hub_hover --population 16 --generations 4 --deadline 2 --seed 7 '
                   '--algorithm nsga2', work, ros_env), 'Pareto front')
    _ok(readme.run('auv-reconfig simulate --mission config/missions/tidal_turbine.yaml --fixed',
                   work, ros_env), 'rsm_fixed', 'vectored_hand')
    out = _ok(readme.run('auv-reconfig simulate --mission config/missions/tidal_turbine.yaml '
                         '--plan', work, ros_env), 'the plan')
    assert out.count('the plan') >= 3  # one row per task
    _ok(readme.run('auv-reconfig simulate --mission config/missions/tidal_turbine.yaml --plan '
                   '--perturb seed=3', work, ros_env), 'truth rms')
    _ok(readme.run('auv-reconfig simulate --mission config/missions/tidal_turbine.yaml --fixed '
                   '--perturb added_mass=1.2,damping=1.2,current_error=0.1:0:0,noise', work,
                   ros_env), 'truth rms')


def test_one_task_missions_and_their_bag(work, ros_env):
    out = _ok(readme.run('auv-reconfig mission --tasks 1 --no-record --quiet', work, ros_env),
              'verdict: complete', '(not recorded)')
    assert 'transit' in out and 'survey ' not in out
    _ok(readme.run('auv-reconfig mission --tasks 1', work, ros_env), 'verdict: complete',
        'recorded')
    assert (work / 'runs' / 'latest' / 'bag' / 'metadata.yaml').is_file()
    _ok(readme.run('auv-reconfig report runs/latest/bag', work, ros_env), 'transit')
    _ok(readme.run('auv-reconfig bag info runs/latest/bag', work, ros_env), 'complete')
    _ok(readme.run('auv-reconfig bag repair runs/latest/bag', work, ros_env),
        'complete already')
    _ok(readme.run('auv-reconfig mission --tasks 1 --perturb seed=3', work, ros_env),
        'verdict: complete')
