"""Supervisor node: goes on without an optimizer; a bad mission file fails alone and clearly.

The absent-optimizer test closes the whole loop in-process (simulator,
controller, allocator, supervisor on one executor) on the first task of the
short mission. The bad-file tests start the installed executables as real
processes in their own process groups, killed at the end whatever happens.
"""

import json
import os
import signal
import subprocess
import time
import types
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from test_plant_loop import write_short_mission

from auv_reconfig.app import mission as bringup
from auv_reconfig.nodes.allocator import AllocatorNode
from auv_reconfig.nodes.controller import ControllerNode
from auv_reconfig.nodes.simulator import SimulatorNode
from auv_reconfig.nodes.supervisor import SupervisorNode
from auv_reconfig.ros.qos import LATCHED_QOS
from auv_reconfig_interfaces.msg import ReconfigurationEvent

REPO = Path(__file__).resolve().parent.parent


def _params(**kw):
    return [Parameter(k, value=v) for k, v in kw.items()]


@pytest.mark.ros
def test_without_an_optimizer_the_mission_flies_its_plan(tmp_path):
    """No optimizer at all: every task flies the plan at once, the refinements say why not."""
    mission = str(write_short_mission(tmp_path))
    vehicle = str(REPO / 'config' / 'vehicles' / 'rsm.yaml')
    results = tmp_path / 'results.json'
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = [
        SimulatorNode(context=ctx, namespace='auv', parameter_overrides=_params(
            vehicle_file=vehicle, mission_file=mission, dt=0.05, real_time_factor=0.0,
            current=[0.1, 0.05, 0.0])),
        ControllerNode(context=ctx, namespace='auv',
                       parameter_overrides=_params(vehicle_file=vehicle)),
        AllocatorNode(context=ctx, namespace='auv',
                      parameter_overrides=_params(vehicle_file=vehicle)),
    ]
    supervisor = SupervisorNode(context=ctx, namespace='auv', parameter_overrides=_params(
        mission_file=mission, task_count=2, settle_time=1.0, control_rate_hz=20.0,
        # The tiny test plan tracks coarsely: what is judged here is what flies.
        max_task_rms=5.0, results_file=str(results)))
    nodes.append(supervisor)
    probe = rclpy.create_node('probe', context=ctx)
    events = []
    probe.create_subscription(ReconfigurationEvent, '/auv/reconfiguration', events.append,
                              LATCHED_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    for n in [*nodes, probe]:
        ex.add_node(n)
    try:
        end = time.monotonic() + 120.0
        while supervisor.exit_code is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert supervisor.exit_code in (0, 3)  # complete, or degraded on the tiny plan
        for _ in range(20):
            ex.spin_once(timeout_sec=0.05)
        # The verdict pauses the simulation: no step after it waits for a command that
        # will not come (a missed step at the end of every mission).
        sim = nodes[0]
        assert sim._finished
        steps = sim.stats.steps
        for _ in range(20):
            ex.spin_once(timeout_sec=0.05)
        assert sim.stats.steps == steps and sim.stats.missed == 0
    finally:
        ex.shutdown()
        for n in [*nodes, probe]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    changes = [e for e in events if e.trigger == 'task_change']
    assert [(e.task_name, e.source, e.new_config.name) for e in changes] == [
        ('transit', 'plan', 'plan_transit'), ('survey', 'plan', 'plan_survey')]
    (asked,) = [e for e in events if e.trigger == 'look_ahead']
    assert not asked.success and 'the optimizer is not available' in asked.message
    doc = json.loads(results.read_text())
    assert [t['source'] for t in doc['tasks']] == ['plan', 'plan']
    assert all(t['completed'] for t in doc['tasks'])
    assert doc['verdict'] in ('complete', 'degraded') and doc['plan_key']


@pytest.fixture
def processes():
    """Started processes; each in its own group, the groups killed at teardown."""
    started = []
    yield started
    for p in started:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=10)


def _exe(name):
    return str(bringup.executable(bringup.install_prefix(), name))


@pytest.mark.system
def test_bad_mission_file_fails_alone_in_one_line(tmp_path, ros_env, processes):
    """The supervisor exits 2 naming the field; the simulator keeps running and answering."""
    bad = write_short_mission(tmp_path, plan=False, **{'speed: 0.4': 'speed: -0.4'})
    sim = subprocess.Popen([_exe('simulator'), '--ros-args', '-p', 'real_time_factor:=1.0'],
                           env=ros_env, start_new_session=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    processes.append(sim)
    sup = subprocess.run([_exe('supervisor'), '--ros-args', '-p', f'mission_file:={bad}'],
                         env=ros_env, capture_output=True, text=True, timeout=120,
                         start_new_session=True)
    assert sup.returncode == 2
    lines = [ln for ln in sup.stderr.splitlines() if ln.strip()]
    assert lines == [f'supervisor: {bad}: tasks[0].speed: must be > 0.0, got -0.4']
    assert 'Traceback' not in sup.stdout + sup.stderr
    assert sim.poll() is None  # the other node is unaffected ...
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('probe', context=ctx)
        client = node.create_client(Trigger, '/simulator/reset')
        assert client.wait_for_service(timeout_sec=60.0)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        future = client.call_async(Trigger.Request())
        ex.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().success  # ... and still answers
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_bringup_refuses_a_bad_mission_before_starting_anything(tmp_path, capsys):
    bad = write_short_mission(tmp_path, plan=False, **{'radius: 2.0': 'radius: 0.0'})
    assert bringup.main(['--mission', str(bad), '--output', str(tmp_path / 'runs'),
                         '--no-record']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'auv-reconfig mission: {bad}: tasks[1].radius: must be > 0.0, got 0.0']
    assert not (tmp_path / 'runs').exists()


def test_bringup_rejects_bad_options(capsys):
    assert bringup.main(['--real-time-factor', '-1']) == 2
    assert '--real-time-factor' in capsys.readouterr().err
    assert bringup.main(['--tasks', '-2']) == 2


def test_node_commands_use_the_installed_params_files():
    prefix = Path('/prefix')
    argv = bringup.node_command(prefix, 'controller', {'kp': [1, 2.5], 'blend_time': 1.0,
                                                       'vehicle_file': 'v.yaml'})
    assert argv[:6] == ['/prefix/lib/auv_reconfig/controller', '--ros-args', '-r',
                        '__ns:=/auv', '--params-file',
                        '/prefix/share/auv_reconfig/config/controller.yaml']
    assert argv[6:] == ['-p', 'kp:=[1.0, 2.5]', '-p', 'blend_time:=1.0', '-p',
                        'vehicle_file:=v.yaml']


class _Watched:
    """What ``SupervisorNode._watch_request`` reads of its node, with the graph scripted."""

    def __init__(self, sent, servers):
        self.graph = set(servers)
        self._request = {'req': types.SimpleNamespace(deadline=20.0, task=types.SimpleNamespace(
            name='survey')), 'future': None, 'sent': sent, 'seen': sent,
            'servers': set(servers)}
        self.client = types.SimpleNamespace(service_is_ready=lambda: bool(self.graph))
        self.policy = types.SimpleNamespace(resend=lambda now: [('resend', now)],
                                            failed=lambda req, why, now: [('failed', why)])
        self.p = {'optimizer_grace': 10.0}
        self.done = []
        self.warned = []
        self.get_logger = lambda: types.SimpleNamespace(warn=self.warned.append)

    def _servers(self):
        return set(self.graph)

    def _do(self, actions):
        self.done += actions


@pytest.mark.parametrize('gone_first', [False, True], ids=['replaced', 'gone and back'])
def test_a_lost_request_goes_to_the_new_optimizer_once_it_has_settled(gone_first):
    from auv_reconfig.nodes.supervisor import RESEND_SETTLE

    watch = SupervisorNode._watch_request
    node = _Watched(sent=100.0, servers={b'old'})
    watch(node, 100.5)
    assert node.done == [] and node._request is not None
    if gone_first:  # the old process's lease ended before the new one came
        node.graph = set()
        watch(node, 103.0)
        assert node.warned and node.done == []
        node.graph = {b'new'}
    else:  # the killed process lingers in the graph beside the new one
        node.graph = {b'old', b'new'}
    watch(node, 104.0)  # first seen: not yet (its service may not be discovered yet)
    watch(node, 104.0 + RESEND_SETTLE - 0.01)
    assert node.done == [] and node._request is not None
    saw = node.graph
    node.graph = set()  # gone again before it settled: the wait starts again
    watch(node, 104.6)
    node.graph = saw
    watch(node, 105.0)
    watch(node, 105.0 + RESEND_SETTLE - 0.01)
    assert node.done == []
    watch(node, 105.0 + RESEND_SETTLE)
    assert node.done == [('resend', 105.0 + RESEND_SETTLE)] and node._request is None
