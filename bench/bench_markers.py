"""What the markers cost the control loop: CPU seconds of the node processes per control step.

Flies ``config/missions/tidal_turbine_short.yaml`` across the node processes
(``auv-reconfig mission``, 50 Hz, real-time factor 5, recorded, no optimizer so
no search shares the CPU) ``--runs`` times with the markers on (the default
4 Hz) and as often with them off (``--visualization-rate 0``), alternating, so
both see the same machine. Every 0.1 s it reads each node process's CPU time
(user + system, ``/proc/<pid>/stat`` through psutil); a run's figure is the CPU
the loop's processes (simulator, controller, allocator, supervisor, recorder)
used from the control loop's first step (the simulator's "control loop closed"
log line) to the last sample before the supervisor exited, divided by the steps
flown in between (``loop_stats.json``). It also times the markers' own work in
this process (building and serialising a tick's arrays as the nodes send them:
the vehicle every tick, its path every ``PATH_EVERY``-th; the tracking shapes every
tick, the mission's structure every ``STRUCTURE_EVERY``-th), which gives the
per-step cost from the rate the loop ran at.

Prints per run, the medians and the on/off ratio, and a ``BENCH`` line.

``--interleave SECONDS`` instead flies the whole shipped mission once
(``config/missions/tidal_turbine.yaml``, recorded, no optimizer, its report and
animation at the end; ``--keep DIR`` keeps its run folder) and switches the
markers on and off every SECONDS of wall time (the nodes' ``visualization_rate_hz``,
set live): segments on and off alternate within one run, so a load that drifts
over minutes weighs on both alike. A segment's steps come from the supervisor's
``mission_status`` stamps (its rate raised to 20 Hz of sim time for the run).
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

import psutil

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / 'config' / 'missions' / 'tidal_turbine_short.yaml'
LOOP = ('simulator', 'controller', 'allocator', 'supervisor', 'recorder')


def _node_name(proc):
    try:
        argv = proc.cmdline()
    except psutil.Error:
        return None
    for arg in argv[:2]:
        name = Path(arg).name
        if name in LOOP and '/lib/auv_reconfig/' in arg:
            return name
    return None


def _cpu(proc):
    try:
        t = proc.cpu_times()
        return t.user + t.system
    except psutil.Error:
        return None


def fly(rate, out):
    """One run; returns its figures (dict)."""
    argv = [sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--mission', str(MISSION),
            '--control-rate', '50', '--real-time-factor', '5', '--no-optimizer', '--quiet',
            '--no-animation', '--output', str(out), '--visualization-rate', str(rate),
            '--timeout', '600']
    load0 = os.getloadavg()[0]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    parent = psutil.Process(proc.pid)
    procs, start, last = {}, None, {}
    run_dir = None
    while proc.poll() is None:
        for child in parent.children(recursive=True):
            if child.pid not in procs:
                name = _node_name(child)
                if name:
                    procs[child.pid] = (name, child)
        if run_dir is None and Path(out).is_dir():
            dirs = [d for d in Path(out).iterdir() if d.is_dir() and d.name != 'latest']
            run_dir = dirs[0] if dirs else None
        sup_alive = any(n == 'supervisor' and p.is_running() for n, p in procs.values())
        if start is None and run_dir is not None:
            log = run_dir / 'logs' / 'simulator.log'
            if log.is_file() and 'control loop closed' in log.read_text(errors='replace'):
                start = {pid: _cpu(p) for pid, (_, p) in procs.items()}
        if start is not None and sup_alive:
            for pid, (_, p) in procs.items():
                c = _cpu(p)
                if c is not None:
                    last[pid] = c
        time.sleep(0.1)
    stdout = proc.stdout.read()
    if proc.returncode != 0:
        raise RuntimeError(f'mission exited {proc.returncode}:\n{stdout[-3000:]}')
    stats = json.loads((run_dir / 'loop_stats.json').read_text())
    per_node = {}
    for pid, (name, _) in procs.items():
        if pid in start and pid in last and start[pid] is not None:
            per_node[name] = per_node.get(name, 0.0) + last[pid] - start[pid]
    steps = stats['steps']
    return {'rate': rate, 'steps': steps, 'rtf': stats['rtf'], 'load': (load0,
                                                                      os.getloadavg()[0]),
            'cpu_ms_per_step': {k: 1e3 * v / steps for k, v in sorted(per_node.items())},
            'total_ms_per_step': 1e3 * sum(per_node.values()) / steps,
            'wall_s': stats['wall_time']}


def _set(node, clients, values, timeout=5.0):
    """Set parameters ``values`` ({name: value}) on every client's node; wait for the answers."""
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterValue
    from rcl_interfaces.srv import SetParameters

    futures = []
    for client in clients:
        params = [Parameter(name=k, value=ParameterValue(type=3, double_value=float(v)))
                  for k, v in values.items() if k in client.accepts]
        futures.append(client.call_async(SetParameters.Request(parameters=params)))
    end = time.monotonic() + timeout
    while time.monotonic() < end and not all(f.done() for f in futures):
        rclpy.spin_once(node, timeout_sec=0.02)


def interleave(segment, rate, out):
    """One full mission with the markers switched every ``segment`` s; its figures."""
    import rclpy
    from rcl_interfaces.srv import SetParameters

    from auv_reconfig.ros.qos import STATUS_QOS
    from auv_reconfig_interfaces.msg import MissionStatus

    mission = REPO / 'config' / 'missions' / 'tidal_turbine.yaml'
    argv = [sys.executable, '-m', 'auv_reconfig.app.cli', 'mission', '--mission', str(mission),
            '--control-rate', '50', '--real-time-factor', '5', '--no-optimizer', '--quiet',
            '--output', str(out), '--timeout', '1500']
    rclpy.init()
    node = rclpy.create_node('bench_markers', namespace='/auv')
    stamp = [None]
    node.create_subscription(MissionStatus, 'mission_status', lambda m: stamp.__setitem__(
        0, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), STATUS_QOS)
    sim = node.create_client(SetParameters, 'simulator/set_parameters')
    sup = node.create_client(SetParameters, 'supervisor/set_parameters')
    sim.accepts, sup.accepts = {'visualization_rate_hz'}, {'visualization_rate_hz',
                                                           'status_rate_hz'}
    load0 = os.getloadavg()[0]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    parent = psutil.Process(proc.pid)
    procs, segments, run_dir, began = {}, [], None, None
    on, mark = True, None
    while proc.poll() is None:
        rclpy.spin_once(node, timeout_sec=0.05)
        for child in parent.children(recursive=True):
            if child.pid not in procs and _node_name(child):
                procs[child.pid] = (_node_name(child), child)
        if run_dir is None and Path(out).is_dir():
            dirs = [d for d in Path(out).iterdir() if d.is_dir() and d.name != 'latest']
            run_dir = dirs[0] if dirs else None
        if not any(n == 'supervisor' and p.is_running() for n, p in procs.values()):
            if began is not None:
                break
            continue
        if began is None and run_dir is not None:
            log = run_dir / 'logs' / 'simulator.log'
            if log.is_file() and 'control loop closed' in log.read_text(errors='replace') \
                    and sim.service_is_ready() and sup.service_is_ready():
                _set(node, [sup], {'status_rate_hz': 20.0})
                began = time.monotonic()
        if began is None or stamp[0] is None:
            continue
        now = time.monotonic()
        if mark is None or now - mark[0] >= segment:
            cpu = {}
            for _, (name, p) in procs.items():
                c = _cpu(p)
                if c is not None:
                    cpu[name] = cpu.get(name, 0.0) + c
            if mark is not None:
                segments.append({'on': on, 'wall': now - mark[0], 'sim': (stamp[0] - mark[1])
                                 * 1e-9, 'cpu': {k: cpu[k] - mark[2].get(k, 0.0)
                                                 for k in cpu}})
                on = not on
                _set(node, [sim, sup], {'visualization_rate_hz': rate if on else 0.0})
            mark = (time.monotonic(), stamp[0], cpu)
    stdout, _ = proc.communicate()
    node.destroy_node()
    rclpy.try_shutdown()
    if proc.returncode != 0:
        raise RuntimeError(f'mission exited {proc.returncode}:\n{stdout[-3000:]}')
    return segments, stdout, (load0, os.getloadavg()[0])


def marker_work(repeat=100):
    """(simulator, supervisor) ms of CPU per marker tick, building and serialising, here.

    As the nodes do it: the simulator's vehicle every tick and its path (here the
    longest it keeps, 2,000 points) every ``PATH_EVERY``-th; the supervisor's
    tracking shapes every tick and the shipped mission's structure every
    ``STRUCTURE_EVERY``-th.
    """
    import numpy as np
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import MarkerArray

    from auv_reconfig.core.faults import ThrusterHealth
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.scene import Trail, mission_shapes, tracking_shapes, vehicle_shapes
    from auv_reconfig.nodes.simulator import PATH_EVERY
    from auv_reconfig.nodes.supervisor import STRUCTURE_EVERY
    from auv_reconfig.ros import markers

    mission = load_mission(REPO / 'config' / 'missions' / 'tidal_turbine.yaml')
    v = mission.vehicle
    trail = Trail(limit=2000)
    for x in np.linspace(0, 99.9, 1999):
        trail.add([x, 0.0, 11.0])
    path = markers.marker(trail.shape(), 0)
    eta = np.array([44.0, 0.0, 12.0, 0.01, 0.02, 0.3])
    az, el, thrust = np.zeros(4), np.radians([0, 0, 90, 90]), np.array([5.0, 6.0, -2.0, 1.0])
    health = ThrusterHealth.healthy(4)
    structure = [markers.marker(s, 0) for s in mission_shapes(mission.tasks, mission.turbine,
                                                               1)]

    def timed(f):
        f()
        t0 = time.process_time()
        for _ in range(repeat):
            f()
        return 1e3 * (time.process_time() - t0) / repeat

    vehicle = timed(lambda: serialize_message(markers.marker_array(
        vehicle_shapes(v, eta, az, el, thrust, health), 10**9)))
    with_path = timed(lambda: serialize_message(MarkerArray(markers=markers.marker_array(
        vehicle_shapes(v, eta, az, el, thrust, health), 10**9).markers + [path])))
    tracking = timed(lambda: serialize_message(MarkerArray(markers=[
        markers.marker(s, 10**9) for s in tracking_shapes(eta, [0.1, 0.0, 0.0],
                                                           [44.0, 0.1, 12.0])])))
    with_structure = timed(lambda: serialize_message(MarkerArray(markers=structure + [
        markers.marker(s, 10**9) for s in tracking_shapes(eta, [0.1, 0.0, 0.0],
                                                           [44.0, 0.1, 12.0])])))
    return (vehicle + (with_path - vehicle) / PATH_EVERY,
            tracking + (with_structure - tracking) / STRUCTURE_EVERY)


def main(argv=None):
    """Run the comparison; print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--runs', type=int, default=3, help='runs with markers on (and as many off)')
    ap.add_argument('--rate', type=float, default=4.0, help='marker rate of the "on" runs, Hz')
    ap.add_argument('--interleave', type=float, default=None, metavar='SECONDS',
                    help='one whole mission, the markers switched every SECONDS of wall time')
    ap.add_argument('--keep', default=None, metavar='DIR',
                    help='with --interleave: the run folder goes to DIR (kept)')
    args = ap.parse_args(argv)
    sim_ms, sup_ms = marker_work()
    print(f'marker work in this process: simulator array {sim_ms:.3f} ms, supervisor array '
          f'{sup_ms:.3f} ms of CPU per tick', flush=True)
    if args.interleave:
        return report_interleaved(args, sim_ms + sup_ms)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            for rate in (args.rate, 0.0) if k % 2 == 0 else (0.0, args.rate):
                r = fly(rate, Path(tmp) / f'run{len(results)}')
                results.append(r)
                nodes = ', '.join(f'{n} {v:.2f}' for n, v in r['cpu_ms_per_step'].items())
                print(f"markers {'on ' if rate else 'off'} ({rate:g} Hz): "
                      f"{r['total_ms_per_step']:.2f} ms CPU/step ({nodes}); {r['steps']} steps, "
                      f"RTF {r['rtf']:.2f}, load {r['load'][0]:.1f} -> {r['load'][1]:.1f}",
                      flush=True)
    on = [r['total_ms_per_step'] for r in results if r['rate']]
    off = [r['total_ms_per_step'] for r in results if not r['rate']]
    ratio = statistics.median(on) / statistics.median(off)
    steps_per_wall_s = statistics.median(r['steps'] / r['wall_s'] for r in results if r['rate'])
    direct = (sim_ms + sup_ms) * args.rate / steps_per_wall_s
    print(f'median CPU per step: on {statistics.median(on):.2f} ms, off '
          f'{statistics.median(off):.2f} ms, ratio {ratio:.3f} (spread on {min(on):.2f}-'
          f'{max(on):.2f}, off {min(off):.2f}-{max(off):.2f}); the markers\' own work: '
          f'{direct:.4f} ms per step at {steps_per_wall_s:.0f} steps/s '
          f'({100 * direct / statistics.median(off):.2f} % of a step)')
    print(f'BENCH markers_on_ms={statistics.median(on):.3f} '
          f'markers_off_ms={statistics.median(off):.3f} ratio={ratio:.4f} '
          f'marker_work_ms_per_step={direct:.5f}')
    return 0


def report_interleaved(args, work_ms):
    """Fly the interleaved run and print its figures."""
    with tempfile.TemporaryDirectory() as tmp:
        segments, stdout, load = interleave(args.interleave, args.rate,
                                            Path(args.keep or tmp))
    segments = [s for s in segments if s['sim'] > 0]
    adjacent = list(zip(segments[::2], segments[1::2], strict=False))
    if not any(a['on'] and not b['on'] for a, b in adjacent):
        raise SystemExit(f'bench_markers: the mission gave {len(segments)} segment(s) of '
                         f'{args.interleave:g} s, not one with the markers on followed by one '
                         'with them off: give --interleave a shorter time')
    rows = {}
    for state in (True, False):
        seg = [s for s in segments if s['on'] == state]
        steps = 50.0 * sum(s['sim'] for s in seg)
        cpu = {}
        for s in seg:
            for k, v in s['cpu'].items():
                cpu[k] = cpu.get(k, 0.0) + v
        rows[state] = (len(seg), steps, {k: 1e3 * v / steps for k, v in sorted(cpu.items())},
                       1e3 * sum(cpu.values()) / steps, steps / sum(s['wall'] for s in seg))
    for state in (True, False):
        n, steps, nodes, total, speed = rows[state]
        print(f"markers {'on ' if state else 'off'}: {n} segments, {steps:.0f} steps, "
              f"{total:.3f} ms CPU/step ({', '.join(f'{k} {v:.3f}' for k, v in nodes.items())})"
              f", {speed:.0f} steps/s")
    def rate_of(seg):
        return sum(seg['cpu'].values()) / seg['sim']

    pairs = [rate_of(a) / rate_of(b) for a, b in adjacent if a['on'] and not b['on']]
    ratio = rows[True][3] / rows[False][3]
    direct = work_ms * args.rate / rows[True][4]
    took = [line for line in stdout.splitlines() if 'animation' in line]
    print(f'on/off CPU per step: {ratio:.4f} (median of {len(pairs)} adjacent pairs '
          f'{statistics.median(pairs):.4f}, spread {min(pairs):.3f}-{max(pairs):.3f}); the '
          f"markers' own work {direct:.4f} ms per step ({100 * direct / rows[False][3]:.2f} % "
          f'of a step); load {load[0]:.1f} -> {load[1]:.1f}')
    print('\n'.join(took))
    print(f'BENCH interleaved_on_ms={rows[True][3]:.4f} interleaved_off_ms={rows[False][3]:.4f} '
          f'ratio={ratio:.4f} pair_median={statistics.median(pairs):.4f} '
          f'marker_work_ms_per_step={direct:.5f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
