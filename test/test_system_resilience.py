"""What users do to a running mission: a second vehicle, a dead optimizer, a busy machine.

Real processes over DDS (loopback), through ``auv-reconfig mission``:

* two vehicles in two namespaces (each with its own clock, optimizer and
  supervisor) on one domain fly at once, both complete, neither sees the other;
* a second mission in the same namespace, or on the same clock, is refused with
  one line naming the domain, and the first one flies on;
* kill -9 of the optimizer: the mission goes on, the bring-up restarts it with
  back-off, the mission completes;
* with both cores kept busy by other processes: every message each node
  published is in the bag (counted per topic), and no control step is missed, the
  loop's nodes in their own processes and composed (the recorder then takes the
  loop's per-step messages in batches);
* kill -9 of the recorder of a composed run: its bag is repaired, the bring-up
  restarts it into ``bag-2``, which gets the loop's batches again, and the run
  ends with the loss counted (exit status 4);
* SIGINT under load: every node is gone within 2 s, with no traceback and no
  FATAL in any log.
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from system_run import LONGER, finish, leftovers, start
from test_plant_loop import write_short_mission

pytestmark = [pytest.mark.system, pytest.mark.slow]


@pytest.fixture
def busy():
    """Both cores kept busy by two spinning processes, for the duration of a test."""
    spinners = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                for _ in range(os.cpu_count() or 2)]
    yield
    for p in spinners:
        p.kill()
        p.wait(timeout=10)


def _wait_for(path_glob, text, proc, timeout=180):
    """Wait until a file matching ``path_glob`` contains ``text``; its path, links resolved.

    ``runs/latest`` points at the run folder, whose name the processes' command lines carry.
    """
    root, pattern = path_glob
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for f in Path(root).glob(pattern):
            if text in f.read_text(errors='replace'):
                return f.resolve()
        assert proc.poll() is None, proc.stdout.read()
        time.sleep(0.2)
    raise AssertionError(f'{text!r} never appeared in {root}/{pattern}')


def _one_domain(ros_env):
    """The run's environment with the bring-up's domain pinned to the run's own."""
    return {**ros_env, 'AUV_RECONFIG_DOMAIN_ID': ros_env['ROS_DOMAIN_ID']}


def test_two_vehicles_in_two_namespaces_fly_at_once(tmp_path, ros_env, procs):
    ros_env = _one_domain(ros_env)
    mission = write_short_mission(tmp_path)
    runs = {}
    for ns in ('auv1', 'auv2'):
        out = tmp_path / ns
        procs.append(start(mission, out, ros_env, '--namespace', ns, '--namespaced-clock',
                           '--no-record', rtf='0'))
        runs[ns] = (procs[-1], out)
        # The second starts once the first is up: its domain check must let it through.
        _wait_for((out, '*/logs/simulator.log'), 'control loop closed', procs[-1])
    done = {ns: finish(p, out) for ns, (p, out) in runs.items()}
    for ns, run in done.items():
        assert run.returncode == 0, run.stdout
        assert f'namespace /{ns}' in run.stdout
        results, loop = run.json('results.json'), run.json('loop_stats.json')
        assert all(t['completed'] and t['source'] in ('plan', 'refined')
                   for t in results['tasks']), results
        assert loop['missed_steps'] == 0
        for node in ('simulator', 'controller', 'allocator', 'supervisor', 'optimizer'):
            log = run.log(node)
            assert f'[{ns}.{node}]' in log
            other = 'auv2' if ns == 'auv1' else 'auv1'
            assert f'/{other}/' not in log
            # Nothing from the other vehicle arrived out of step.
            assert 'does not follow' not in log and 'ignored' not in log, (ns, node)
        # Each flew what the in-process model predicts for it.
        for row in run.json('summary.json')['tasks']:
            assert abs(row['rms'] / row['inprocess_rms'] - 1.0) <= 0.10, (ns, row['name'])
        assert not leftovers(run.run_dir)


def test_a_second_mission_on_the_same_names_is_refused(tmp_path, ros_env, procs):
    ros_env = _one_domain(ros_env)
    mission = write_short_mission(tmp_path, **LONGER)
    first = start(mission, tmp_path / 'first', ros_env, '--no-record', rtf='1')
    procs.append(first)
    _wait_for((tmp_path / 'first', '*/logs/simulator.log'), 'control loop closed', first)
    for extra in ((), ('--namespace', 'auv2')):  # same namespace; same /clock
        second = start(mission, tmp_path / 'second', ros_env, '--no-record', *extra)
        procs.append(second)
        out, _ = second.communicate(timeout=120)
        assert second.returncode == 2, out
        lines = out.strip().splitlines()
        assert len(lines) == 1 and 'Traceback' not in out, out
        domain = ros_env['ROS_DOMAIN_ID']
        # On one machine the claim refuses it before any node starts (DDS would see the
        # first mission's nodes only once they run).
        assert lines[0].startswith(f'auv-reconfig mission: ROS domain {domain} '), out
        assert 'is claimed by process' in lines[0], out
    assert first.poll() is None  # the first mission flies on
    first.send_signal(signal.SIGINT)
    first.communicate(timeout=60)


def test_two_missions_started_at_once_on_the_same_names_one_is_refused(tmp_path, ros_env,
                                                                        procs):
    """Started together, neither sees the other's nodes yet: the claim decides, not DDS."""
    ros_env = _one_domain(ros_env)
    mission = write_short_mission(tmp_path)
    both = [start(mission, tmp_path / name, ros_env, '--no-record', '--tasks', '1', rtf='0')
            for name in ('a', 'b')]
    procs.extend(both)
    outs = [p.communicate(timeout=300)[0] for p in both]
    codes = sorted(p.returncode for p in both)
    assert codes in ([0, 2], [2, 3]), (codes, outs)
    loser = [o for p, o in zip(both, outs, strict=True) if p.returncode == 2][0]
    lines = loser.strip().splitlines()
    assert len(lines) == 1 and 'is claimed by process' in lines[0], loser
    assert 'Traceback' not in loser
    # The loser started no node: no run folder of it, no log.
    name = 'a' if both[0].returncode == 2 else 'b'
    assert not list((tmp_path / name).glob('*/logs')), name


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_killed_optimizer_is_restarted_and_the_mission_completes(tmp_path, ros_env, procs,
                                                                  busy, composed):
    """Killed while it refines the next task, both cores busy: asked again when it is back.

    Both ways: the supervisor in its own process, and in the composed loop
    (``--composed``, what ``make mission`` runs), where its log is the loop's.
    """
    # A 41 s transit at a real-time factor of 1 gives the look-ahead a 28.7 s deadline: room
    # for the restart (1 s back-off, then the new process loads its kernels at full priority
    # beside the loop and two spinners: 3-6 s here) and the search sent again with what is
    # left (the killed process lingers in the graph until its DDS lease ends: 20 s).
    farther = {**LONGER, 'start: [0.0, 0.0, 3.0]': 'start: [-9.0, 0.0, 3.0]'}
    mission = write_short_mission(tmp_path, **farther)
    out = tmp_path / 'runs'
    proc = start(mission, out, ros_env, '--no-record', *(['--composed'] if composed else []),
                 rtf='1')
    procs.append(proc)
    sup_log = 'loop' if composed else 'supervisor'
    log = _wait_for((out, f'*/logs/{sup_log}.log'), 'survey: asking for a refinement', proc)
    run_dir = log.parent.parent
    (pid,) = [p for p in leftovers(run_dir)
              if '/optimizer' in Path(f'/proc/{p}/cmdline').read_text()]
    os.kill(pid, signal.SIGKILL)
    run = finish(proc, out)
    assert run.returncode in (0, 3), run.stdout  # complete (or degraded on the tiny plan)
    assert 'bring-up: optimizer died (status -9); the mission goes on without it' in run.stdout
    summary = run.json('summary.json')
    events = [(e['node'], e['event']) for e in summary['node_events']]
    assert ('optimizer', 'died') in events and ('optimizer', 'restarted') in events
    results = run.json('results.json')
    assert all(t['completed'] for t in results['tasks'])
    sup = run.log(sup_log)
    assert 'Segmentation fault' not in sup and 'Traceback' not in sup
    # The request the dead optimizer took with it was sent again to the new one, with the
    # deadline that was left, and answered within it.
    assert 'asking it again with the' in sup, sup[-3000:]
    answered = [e for e in results['reconfigurations']
                if e['trigger'] == 'look_ahead' and e['task'] == 'survey' and e['success']]
    assert answered, results['reconfigurations']
    resent = answered[0]
    assert resent['latency'] <= resent['optimizer']['deadline'] + 2.0, resent
    assert not leftovers(run_dir)


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_under_load_every_published_message_is_recorded(tmp_path, ros_env, procs, busy,
                                                        composed):
    mission = write_short_mission(tmp_path)
    out = tmp_path / 'runs'
    proc = start(mission, out, ros_env, *(['--composed'] if composed else []), rtf='0')
    procs.append(proc)
    run = finish(proc, out)
    assert run.returncode == 0, run.stdout
    counts = run.json('summary.json')['messages']
    short = {t: c for t, c in counts.items() if c['published'] != c['recorded']}
    assert not short, short
    assert counts['/auv/odom']['recorded'] > 1000
    assert all(c['published'] > 0 for c in counts.values()), counts
    assert run.json('loop_stats.json')['missed_steps'] == 0


def test_a_killed_recorder_is_restarted_and_takes_the_loops_batches_again(tmp_path, ros_env,
                                                                          procs):
    from auv_reconfig.recording import BagReader

    mission = write_short_mission(tmp_path, **LONGER)
    out = tmp_path / 'runs'
    proc = start(mission, out, ros_env, '--composed', rtf='1')
    procs.append(proc)
    log = _wait_for((out, '*/logs/loop.log'), 'control loop closed; stepping', proc)
    run_dir = log.parent.parent
    time.sleep(2.0)
    (pid,) = [p for p in leftovers(run_dir)
              if '/recorder' in Path(f'/proc/{p}/cmdline').read_text()]
    os.kill(pid, signal.SIGKILL)
    run = finish(proc, out)
    # What was published while no recorder listened is missing, and counted.
    assert run.returncode == 4, run.stdout
    assert 'bring-up: bag was cut short (recorder killed): repaired' in run.stdout, run.stdout
    events = [(e['node'], e['event']) for e in run.json('summary.json')['node_events']]
    assert ('recorder', 'died') in events and ('recorder', 'restarted') in events
    assert run.json('results.json')['tasks'][-1]['completed']
    first, second = BagReader(run_dir / 'bag'), BagReader(run_dir / 'bag-2')
    for bag in (first, second):
        assert '/auv/record_batch' not in bag.topics
        # The per-step topics, from the loop's batches, before the kill and after.
        for topic in ('/auv/odom', '/clock', '/auv/thruster_command', '/auv/reference'):
            assert bag.topics[topic].count > 50, (bag.mcap_path, topic, bag.topics[topic])
    assert run.json('loop_stats.json')['missed_steps'] == 0
    assert not leftovers(run_dir)


def test_sigint_under_load_every_node_gone_within_2_s(tmp_path, ros_env, procs, busy):
    mission = write_short_mission(tmp_path, **LONGER)
    out = tmp_path / 'runs'
    proc = start(mission, out, ros_env, rtf='1')
    procs.append(proc)
    log = _wait_for((out, '*/logs/supervisor.log'), 'transit: applying', proc)
    run_dir = log.parent.parent
    nodes = leftovers(run_dir)
    names = {p: Path(f'/proc/{p}/cmdline').read_bytes().split(b'\0')[0].decode().rsplit('/')[-1]
             for p in nodes}
    assert len(nodes) >= 6  # recorder, optimizer, simulator, controller, allocator, supervisor
    t0 = time.monotonic()
    for pid in nodes:  # as ros2 launch does on Ctrl-C: SIGINT to every process
        os.kill(pid, signal.SIGINT)
    gone = {}
    while len(gone) < len(nodes) and time.monotonic() - t0 < 10.0:
        for pid in nodes:
            if pid not in gone and not Path(f'/proc/{pid}').exists():
                gone[pid] = time.monotonic() - t0
            elif pid not in gone and 'Z' in Path(f'/proc/{pid}/stat').read_text().split()[2]:
                gone[pid] = time.monotonic() - t0  # exited, not yet reaped
        time.sleep(0.01)
    proc.communicate(timeout=60)
    assert len(gone) == len(nodes), 'a node ignored SIGINT'
    took = {names[p]: round(t, 2) for p, t in gone.items()}
    assert max(took.values()) <= 2.0, took
    print('s from SIGINT to exit:', took)
    for f in (run_dir / 'logs').glob('*.log'):
        text = f.read_text()
        assert 'Traceback' not in text and 'FATAL' not in text, (f.name, text[-2000:])
        assert not re.search(r'Exception in .* callback', text), f.name
