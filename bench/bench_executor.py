"""What the loop nodes' executor costs: CPU per control step and per message, per node.

``python bench/bench_executor.py [--runs 2] [--variants events,single]`` flies the short
three-task mission of the tests (``test/test_plant_loop.py``) across the node processes
(``auv-reconfig mission --no-optimizer --no-record``, 50 Hz, as fast as the loop closes;
each task held 2 s of wall time for the absent optimizer)
once per variant and repeat, the variants interleaved so that a change in the machine's
load hits them alike. ``AUV_RECONFIG_EXECUTOR`` selects each variant's executor of the
loop nodes (``ros/runner.py``: ``events`` = rclpy's EventsExecutor, ``single`` = the
SingleThreadedExecutor). Every 0.1 s it reads each node process's CPU time (user +
system, ``/proc/<pid>/stat``); the last reading before the process ends is its cost.

Per node it prints CPU ms per control step and µs per message handled, where a
message handled is one taken from a subscription (counted as its publisher's
``counts/*.json`` says, ``/clock`` included for the sim-time nodes) or one
published. The machine's load average is printed before and after: compare the
variants' ratios within one run.

Every process runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a run-unique
ROS_DOMAIN_ID (set here when the caller has not).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
sys.path.insert(0, str(ROOT / 'test'))

LOOP = ('simulator', 'controller', 'allocator', 'supervisor')
# What each loop node takes from the suite (README's node table); the sim-time nodes
# also take /clock.
SUBSCRIBES = {
    'simulator': ('/auv/thruster_command', '/auv/thruster_setpoint'),
    'controller': ('/auv/odom', '/auv/reference', '/auv/thruster_command', '/clock'),
    'allocator': ('/auv/wrench_desired', '/auv/thruster_state', '/clock'),
    'supervisor': ('/auv/odom', '/auv/thruster_state', '/auv/control_integral', '/auv/faults',
                   '/diagnostics', '/clock'),
}
TICK = os.sysconf('SC_CLK_TCK')


def _cpu_seconds(pid):
    """User + system CPU s of process ``pid`` (None once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK


def _node_of(pid, marker):
    try:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    except OSError:
        return None
    if not any(marker.encode() in a for a in argv):
        return None
    for a in argv[:3]:
        name = Path(a.decode(errors='replace')).name
        if name in LOOP:
            return name
    return None


def fly(mission, out, executor):
    """One mission with ``executor``: ({node: CPU s}, steps, {topic: published})."""
    env = {**os.environ, 'AUV_RECONFIG_EXECUTOR': executor}
    argv = [sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--mission', str(mission),
            '--real-time-factor', '0', '--control-rate', '50', '--output', str(out),
            '--no-optimizer', '--optimizer-wait', '2', '--no-record', '--quiet',
            '--timeout', '600']
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    cpu, pids = {}, {}
    while proc.poll() is None:
        for entry in Path('/proc').iterdir():
            if entry.name.isdigit() and int(entry.name) not in pids:
                node = _node_of(int(entry.name), str(out))
                if node:
                    pids[int(entry.name)] = node
        for pid, node in pids.items():
            c = _cpu_seconds(pid)
            if c is not None:
                cpu[node] = c
        time.sleep(0.1)
    text = proc.stdout.read()
    if proc.returncode not in (0, 1):
        raise SystemExit(f'bench_executor: the mission ended with status {proc.returncode}:\n'
                         f'{text[-2000:]}')
    (run_dir,) = sorted(Path(out).iterdir())
    steps = json.loads((run_dir / 'loop_stats.json').read_text())['steps']
    published = {}
    for f in (run_dir / 'counts').glob('*.json'):
        for topic, n in json.loads(f.read_text()).items():
            published[topic] = published.get(topic, 0) + n
    mine = {node: sum(json.loads((run_dir / 'counts' / f'{node}.json').read_text()).values())
            for node in LOOP}
    handled = {node: mine[node] + sum(published.get(t, 0) for t in SUBSCRIBES[node])
               for node in LOOP}
    return cpu, steps, handled


def main(argv=None):
    """Fly the variants, print the table and the BENCH line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=2, help='missions per variant')
    ap.add_argument('--variants', default='events,single')
    args = ap.parse_args(argv)
    from test_plant_loop import write_short_mission

    variants = args.variants.split(',')
    load0 = os.getloadavg()
    print(f'bench_executor: load average {load0[0]:.2f} before, {os.cpu_count()} cores',
          flush=True)
    per_step = {v: {n: [] for n in (*LOOP, 'total')} for v in variants}
    per_msg = {v: {n: [] for n in LOOP} for v in variants}
    with tempfile.TemporaryDirectory(prefix='bench_executor_') as tmp:
        mission = write_short_mission(tmp)
        for r in range(args.runs):
            for v in variants:
                cpu, steps, handled = fly(mission, Path(tmp) / f'{v}_{r}', v)
                for n in LOOP:
                    per_step[v][n].append(1e3 * cpu.get(n, float('nan')) / steps)
                    per_msg[v][n].append(1e6 * cpu.get(n, float('nan')) / handled[n])
                per_step[v]['total'].append(1e3 * sum(cpu.get(n, 0.0) for n in LOOP) / steps)
                print(f'  {v} run {r + 1}: {steps} steps, ' + ', '.join(
                    f'{n} {per_step[v][n][-1]:.2f}' for n in (*LOOP, 'total'))
                    + ' ms CPU/step', flush=True)
    load1 = os.getloadavg()
    print(f'\nmedian CPU per control step, ms (per message handled, µs); load average '
          f'{load0[0]:.2f} before, {load1[0]:.2f} after')
    print('| node | ' + ' | '.join(variants) + ' |')
    print('|---|' + '---|' * len(variants))
    for n in (*LOOP, 'total'):
        cells = []
        for v in variants:
            cell = f'{statistics.median(per_step[v][n]):.2f}'
            if n in per_msg[v]:
                cell += f' ({statistics.median(per_msg[v][n]):.0f} µs)'
            cells.append(cell)
        print(f'| {n} | ' + ' | '.join(cells) + ' |')
    if len(variants) == 2:
        a, b = variants
        ratio = statistics.median(per_step[b]['total']) / statistics.median(per_step[a]['total'])
        print(f'\nBENCH {b}_over_{a}={ratio:.3f} ' + ' '.join(
            f'{v}_ms_per_step={statistics.median(per_step[v]["total"]):.3f}' for v in variants))


if __name__ == '__main__':
    main()
