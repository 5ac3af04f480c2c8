"""Every command the README shows is run, exactly as written, by some test.

A test runs a README command through ``readme.run(<the command as a string>)``,
which refuses a string that is not a README command; this test reads every test
module for those strings and requires each README command among them. Blocks the
README marks as not run by the tests say why in the README itself, and hold
nothing else.
"""

import ast
from pathlib import Path

import readme

TESTS = Path(__file__).resolve().parent


def _run_strings():
    """Every constant string given to readme.run(...) in the test modules."""
    found = {}
    for path in sorted(TESTS.glob('test_*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == 'run' and isinstance(node.func.value, ast.Name)
                    and node.func.value.id == 'readme' and node.args
                    and isinstance(node.args[0], ast.Constant)):
                found.setdefault(node.args[0].value, []).append(path.name)
    return found


def test_every_readme_command_is_run_by_a_test():
    runs = _run_strings()
    missing = [c for c in readme.commands() if c not in runs and c != 'make test']
    assert not missing, f'README commands no test runs as written: {missing}'


def test_what_the_tests_do_not_run_says_why():
    manual = [why for _, _, why in readme.blocks() if why is not None]
    assert manual  # the ROS install block, the long studies
    for why in manual:
        assert why.startswith('not run by the tests') and '(' in why, why
    # Only what cannot run here: a ROS install of the user's, and the full studies.
    assert set(readme.commands(manual=True)) <= {
        'mkdir -p ~/ws/src && cd ~/ws/src && git clone <this repository> auv_reconfig',
        'cd ~/ws',
        'colcon build --paths src/auv_reconfig src/auv_reconfig/auv_reconfig_interfaces',
        'source install/setup.bash', 'ros2 launch auv_reconfig mission.launch.py',
        'auv-reconfig results', 'auv-reconfig faults', 'make study',
    } | {c for c in readme.commands(manual=True) if c.startswith('pip install numpy==')}


def test_make_test_is_what_ci_runs():
    """``make test`` is the one README command not run by a test: CI runs it."""
    ci = (TESTS.parent / '.ci' / 'run').read_text()
    assert 'make test' in ci.split('\n')[-2] or 'make test' in ci
