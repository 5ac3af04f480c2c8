"""What the control loop costs: CPU ms per control step of every node process.

Flies ``config/missions/tidal_turbine_short.yaml`` (three tasks, 4,208 control
steps at 50 Hz with the settling between them) across the node processes with
``auv-reconfig mission --no-optimizer`` (no search shares the CPU), ``--runs``
times in each of six ways, alternating so that all see the same machine: as
fast as the loop closes (``--real-time-factor 0``) without and with the
recorder, and at a real-time factor of 5 with it, each with the loop's four nodes
in their own processes (``separate``) and composed in one (``composed``,
``--composed``). The figures are the bring-up's own, written to every run's
``loop_stats.json`` (``app.cpu``): each process's CPU time (user + system, from
the OS) over the control loop's wall-clock window, start-up and shutdown left
out, divided by the steps taken.

Prints one row per run, the medians per way and node, and the line
``BENCH loop_cpu_ms_per_step=<total, recorder on, as fast as it closes>
loop_cpu_ms_per_step_no_record=<..> loop_cpu_ms_per_step_rtf5=<..>
loop_rtf=<achieved, real_time_factor 0> loop_rtf_at_5=<achieved at 5>`` for the
composed loop (what ``make mission`` flies), then the same five with ``_separate``
for the separate processes.
``--quick`` flies only the first task, once each way (a check that the bench works).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from auv_reconfig.app.cpu import LOOP_NODES as NODES

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / 'config' / 'missions' / 'tidal_turbine_short.yaml'
# (label, real-time factor, recorded, composed)
WAYS = tuple((f"{'composed' if composed else 'separate'} rtf {rtf}{' rec' if record else ''}",
              rtf, record, composed)
             for composed in (False, True)
             for rtf, record in (('0', False), ('0', True), ('5', True)))


def fly(rtf, record, out, tasks=0, composed=False):
    """One run of the mission; returns its loop_stats.json with the load around it."""
    argv = [sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--mission', str(MISSION),
            '--control-rate', '50', '--real-time-factor', rtf, '--no-optimizer', '--quiet',
            '--no-animation', '--output', str(out), '--timeout', '900', '--tasks', str(tasks)]
    if not record:
        argv.append('--no-record')
    if composed:
        argv.append('--composed')
    load = os.getloadavg()[0]
    run = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise SystemExit(f'bench_loop: the mission exited {run.returncode}:\n'
                         f'{(run.stdout + run.stderr)[-3000:]}')
    stats = json.loads((Path(out) / 'latest' / 'loop_stats.json').read_text())
    stats['load'] = (load, os.getloadavg()[0])
    return stats


def _row(label, stats):
    cpu = stats['cpu_ms_per_step']
    nodes = ' '.join(f'{cpu.get(n, 0.0):7.2f}' for n in NODES)
    return (f"{label:<20} {stats['steps']:>6} {stats['rtf']:6.2f} {nodes} "
            f"{cpu['loop_total']:7.2f}   load {stats['load'][0]:.1f}-{stats['load'][1]:.1f}")


def main(argv=None):
    """Fly every way ``--runs`` times, print the rows, the medians and the BENCH line."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=3, help='runs of each way (default 3)')
    ap.add_argument('--quick', action='store_true', help='the first task, once each way')
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f'--runs: must be >= 1, got {args.runs}')
    runs, tasks = (1, 1) if args.quick else (args.runs, 0)
    head = (f"{'way':<20} {'steps':>6} {'rtf':>6} "
            + ' '.join(f'{n[:7]:>7}' for n in NODES) + f" {'total':>7}   (CPU ms per step)")
    print(f'bench_loop: {MISSION.name}, 50 Hz, no optimizer, {runs} run(s) of each way, '
          f'{os.cpu_count()} cores')
    print(head)
    got = {label: [] for label, *_ in WAYS}
    with tempfile.TemporaryDirectory(prefix='bench_loop_') as tmp:
        for i in range(runs):
            for label, rtf, record, composed in WAYS:
                stats = fly(rtf, record, Path(tmp) / f'{i}_{rtf}_{int(record)}_{int(composed)}',
                            tasks, composed)
                got[label].append(stats)
                print(_row(label, stats), flush=True)
    print('\nmedians')
    print(head)
    med = {}
    for label, stats in got.items():
        cpu = {n: statistics.median(s['cpu_ms_per_step'].get(n, 0.0) for s in stats)
               for n in (*NODES, 'loop_total')}
        med[label] = {'rtf': statistics.median(s['rtf'] for s in stats), 'cpu': cpu}
        print(_row(label, {'steps': stats[0]['steps'], 'rtf': med[label]['rtf'],
                           'cpu_ms_per_step': cpu,
                           'load': (stats[0]['load'][0], stats[-1]['load'][1])}))
    figures = []
    for suffix, block in (('', WAYS[3:]), ('_separate', WAYS[:3])):
        bare, fast, paced = (med[label] for label, *_ in block)
        figures.append(f"loop_cpu_ms_per_step{suffix}={fast['cpu']['loop_total']:.2f} "
                       f"loop_cpu_ms_per_step_no_record{suffix}={bare['cpu']['loop_total']:.2f} "
                       f"loop_cpu_ms_per_step_rtf5{suffix}={paced['cpu']['loop_total']:.2f} "
                       f"loop_rtf{suffix}={fast['rtf']:.2f} "
                       f"loop_rtf_at_5{suffix}={paced['rtf']:.2f}")
    print('\nBENCH ' + ' '.join(figures))
    return 0


if __name__ == '__main__':
    sys.exit(main())
