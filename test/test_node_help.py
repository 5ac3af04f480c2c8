"""``<node> --help`` and ``auv-reconfig --help``: usage and parameters, exit 0, nothing started.

Each installed executable (``install/auv_reconfig/lib/auv_reconfig/<node>``, what
``ros2 run auv_reconfig <node>`` runs) is run with ``--help``: it exits 0 at once,
prints a usage line and every parameter of its ``PARAMS`` table with its default
and range, and starts no node (no
log line of a running node, no DDS participant left). ``--help`` after
``--ros-args`` is a ROS argument, not ours (checked in the fast tier).
"""

import importlib
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auv_reconfig.app import suite
from auv_reconfig.graph import names
from auv_reconfig.ros.help import params_help, wants_help

REPO = Path(__file__).resolve().parent.parent
LIB = REPO / 'install' / 'auv_reconfig' / 'lib' / 'auv_reconfig'
NODES = [s.name for s in suite.SUITE] + [names.REPLAY, names.LOOP]


def test_help_is_asked_before_ros_arguments_only():
    assert wants_help(['--help']) and wants_help(['-h']) and wants_help(['x', '--help'])
    assert not wants_help([]) and not wants_help(['--ros-args', '--help'])


def test_help_lists_ranges_and_defaults():
    from auv_reconfig.nodes import simulator

    text = params_help('simulator', simulator.__doc__, simulator.PARAMS)
    assert text.startswith('usage: ros2 run auv_reconfig simulator')
    assert "dt (double, [0.001, 1], read-only after start-up) = 0.02" in text
    assert "real_time_factor (double, [0, inf]) = 5.0" in text
    assert "perturbation_seed (int, [-1, 2147483647], read-only after start-up) = -1" in text
    assert "current (double[], each in [-3, 3]) = [0.0, 0.0, 0.0]" in text


@pytest.mark.system
@pytest.mark.parametrize('node', NODES)
def test_every_node_answers_help_without_starting(node, ros_env):
    t0 = time.monotonic()
    out = subprocess.run([str(LIB / node), '--help'], env=ros_env, capture_output=True,
                         text=True, timeout=120)
    took = time.monotonic() - t0
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.startswith('usage:'), text[:300]
    assert '[INFO]' not in text + out.stderr, 'a node started'
    module = importlib.import_module(f'auv_reconfig.nodes.{node}')
    if node == names.LOOP:  # composed: every member's parameters, under its name
        for member in names.LOOP_MEMBERS:
            assert f'\n{member} (defaults in config/{member}.yaml' in text, member
            for p in importlib.import_module(f'auv_reconfig.nodes.{member}').PARAMS:
                assert f'  {p.name} (' in text and f') = {p.default!r}' in text, p.name
    elif node != names.REPLAY:
        for p in module.PARAMS:
            assert f'  {p.name} (' in text and f') = {p.default!r}' in text, p.name
    else:  # replay: its own argparse help, with defaults
        assert '--rate RATE' in text and '(default: 1.0)' in text
    print(f'{node} --help: {took:.2f} s')


@pytest.mark.system
def test_the_command_line_answers_help(ros_env):
    for argv in (['--help'], ['mission', '--help'], ['report', '--help'], ['plan', '--help']):
        out = subprocess.run([sys.executable, '-m', 'auv_reconfig.app.cli', *argv],
                             env=ros_env, capture_output=True, text=True, timeout=120,
                             cwd=REPO)
        assert out.returncode == 0, (argv, out.stderr)
        assert out.stdout.startswith('usage: auv-reconfig'), (argv, out.stdout[:200])
    out = subprocess.run([sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--help'],
                         env=ros_env, capture_output=True, text=True, timeout=120, cwd=REPO)
    assert '--live' in out.stdout and '--visualization-rate' in out.stdout


def test_the_composed_loop_holds_the_loop_members_in_their_order():
    from auv_reconfig.nodes import loop

    assert tuple(c.__module__.rsplit('.', 1)[-1] for c in loop.MEMBERS) == names.LOOP_MEMBERS
