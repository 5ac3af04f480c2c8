"""``auv-reconfig mission``: the whole mission across the separate node processes.

Starts every node as its own process from ``<install>/lib/auv_reconfig/<name>``
with ``--ros-args --params-file <share>/config/<name>.yaml`` and the overrides
of this run, all with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and one
``ROS_DOMAIN_ID`` picked for the run; waits for the supervisor to finish the
mission; then stops the others. Ctrl-C, SIGTERM or the death of any node shuts
everything down: each child runs in its own process group, which gets SIGINT,
then SIGTERM, then SIGKILL after timeouts, so no process is left behind (and a
child whose parent dies gets SIGTERM from the kernel).

The run goes to ``<output>/<UTC timestamp>/``: node logs, the run's parameter
overrides per node (``params/``), ``results.json``
(supervisor), ``loop_stats.json`` (simulator), ``summary.json`` and, when the
recorder executable is installed, ``bag/`` plus the report of
``auv-reconfig report``. At the end a per-task table is printed: configuration
chosen, tracking RMS and energy of the distributed run, the in-process rollout
of the same configuration from the same initial state, the fixed
configuration's figures (vehicle baseline, in-process rollout), and the
control-loop and reconfiguration timings.
"""

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

from auv_reconfig.ros import names

NODES = names.NODES
RECORDER = names.RECORDER
PACKAGE = 'auv_reconfig'
STOP_TIMEOUTS = (5.0, 3.0, 2.0)  # s after SIGINT, SIGTERM, SIGKILL
# Log line of a node that is ready: the ones started before it wait for it.
READY_MARKERS = {'optimizer': 'serving ', RECORDER: 'recording '}


class BringupError(Exception):
    """A problem the user can fix; printed as one line."""


# -- locating the install -----------------------------------------------------------
def install_prefix():
    """The prefix holding lib/auv_reconfig/<node> (from AMENT_PREFIX_PATH, else ./install)."""
    candidates = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                  if p]
    candidates.append(Path(__file__).resolve().parents[1] / 'install' / PACKAGE)
    for prefix in candidates:
        if (prefix / 'lib' / PACKAGE / 'supervisor').is_file():
            return prefix
    raise BringupError('the node executables are not installed (no lib/auv_reconfig/'
                       'supervisor under AMENT_PREFIX_PATH); run make setup and source '
                       'tools/env.sh')


def executable(prefix, name):
    """Path of a node executable."""
    return prefix / 'lib' / PACKAGE / name


def params_file(prefix, name):
    """Path of a node's installed default parameter file."""
    return prefix / 'share' / PACKAGE / 'config' / f'{name}.yaml'


def domain_id():
    """The run's ROS domain: AUV_RECONFIG_DOMAIN_ID if pinned, else 1 + pid % 100."""
    pinned = os.environ.get('AUV_RECONFIG_DOMAIN_ID')
    if pinned:
        if not pinned.isdigit() or int(pinned) > 100:
            raise BringupError(f'AUV_RECONFIG_DOMAIN_ID: must be an integer 0..100, got '
                               f'{pinned!r}')
        return int(pinned)
    return 1 + os.getpid() % 100


def _fmt(value):
    """A ROS parameter value on the command line (floats always with a point)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return '.inf' if value == math.inf else repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_fmt(float(v)) for v in value) + ']'
    return str(value)


def node_command(prefix, name, overrides, run_params=None, namespace=names.DEFAULT_NAMESPACE):
    """Argv of one node: executable, namespace, its params file, then this run's overrides.

    With ``run_params`` (a path) the overrides are written there as a second
    parameter file (a record of the run, and the run folder on every child's
    command line); otherwise they go as ``-p name:=value``.
    """
    argv = [str(executable(prefix, name)), '--ros-args', '-r',
            f'__ns:=/{namespace.strip("/")}', '--params-file', str(params_file(prefix, name))]
    if run_params is not None:
        import yaml

        values = {k: ([float(x) for x in v] if isinstance(v, (list, tuple)) else v)
                  for k, v in overrides.items()}
        Path(run_params).write_text(yaml.safe_dump({f'/**/{name}': {'ros__parameters': values}}))
        return argv + ['--params-file', str(run_params)]
    for key, value in overrides.items():
        argv += ['-p', f'{key}:={_fmt(value)}']
    return argv


# -- processes ------------------------------------------------------------------------
# SIGTERM to a child if the bring-up itself dies (even by SIGKILL). Set by an exec
# shim rather than preexec_fn, which is unsafe while the log-pump threads run.
_PDEATHSIG = ['setpriv', '--pdeathsig', 'TERM', '--'] if shutil.which('setpriv') else []


class Child:
    """One node process in its own process group, its output in a log file."""

    def __init__(self, name, argv, env, log_path, echo=False, ready_marker=None):
        self.name = name
        self.log_path = log_path
        self.ready = threading.Event()
        self._marker = ready_marker
        if ready_marker is None:
            self.ready.set()
        self._log = open(log_path, 'w', encoding='utf-8')  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([*_PDEATHSIG, *argv], env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, text=True, bufsize=1)
        self._thread = threading.Thread(target=self._pump, args=(echo,), daemon=True)
        self._thread.start()

    def _pump(self, echo):
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            if self._marker and self._marker in line:
                self.ready.set()
            if echo:
                sys.stdout.write(f'[{self.name}] {line}')
                sys.stdout.flush()

    def poll(self):
        """Exit status, or None while running."""
        return self.proc.poll()

    def signal_group(self, sig):
        """Send ``sig`` to the child's whole process group."""
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def tail(self, lines=5):
        """The last lines of the child's log."""
        try:
            text = self.log_path.read_text(encoding='utf-8', errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])

    def close(self):
        """Wait for the output pump and close the log."""
        self._thread.join(timeout=2.0)
        self._log.close()


def stop_all(children):
    """SIGINT every group, then SIGTERM, then SIGKILL those still running."""
    for sig, timeout in zip((signal.SIGINT, signal.SIGTERM, signal.SIGKILL), STOP_TIMEOUTS,
                            strict=True):
        alive = [c for c in children if c.poll() is None]
        if not alive:
            break
        for c in alive:
            c.signal_group(sig)
        end = time.monotonic() + timeout
        while time.monotonic() < end and any(c.poll() is None for c in alive):
            time.sleep(0.05)
    for c in children:
        # The leader may be gone while others of its group linger: make sure.
        c.signal_group(signal.SIGKILL)
        try:
            c.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            pass
        c.close()


# -- the run ----------------------------------------------------------------------------
def _wait_ready(child, timeout, interrupted):
    """Wait until ``child`` is ready, dies, the user interrupts, or ``timeout`` s pass."""
    end = time.monotonic() + timeout
    while not child.ready.wait(0.1):
        if child.poll() is not None or interrupted or time.monotonic() > end:
            return child.ready.is_set() or child.poll() is not None or bool(interrupted)
    return True


def parse_args(argv):
    """Command-line options of ``auv-reconfig mission``."""
    ap = argparse.ArgumentParser(prog='auv-reconfig mission', description=__doc__.split(
        '\n\n')[0])
    ap.add_argument('--mission', default=None, help='mission YAML (default: the installed '
                    'config/missions/tidal_turbine.yaml)')
    ap.add_argument('--real-time-factor', type=float, default=5.0,
                    help='sim s per wall s at most; 0 or inf = as fast as possible (default 5)')
    ap.add_argument('--control-rate', type=float, default=50.0,
                    help='control and simulation rate, Hz (default 50; 0 = the mission file\'s)')
    ap.add_argument('--tasks', type=int, default=0, help='run only the first N tasks (0 = all)')
    ap.add_argument('--output', default='runs', help='directory for the run folder (default '
                    'runs/)')
    ap.add_argument('--no-record', action='store_true', help='do not start the recorder')
    ap.add_argument('--optimizer-wait', type=float, default=120.0,
                    help='wall s the supervisor waits for the optimizer to appear')
    ap.add_argument('--no-optimizer', action='store_true',
                    help='do not start the optimizer (the mission runs on the baseline)')
    ap.add_argument('--timeout', type=float, default=0.0,
                    help='wall s after which the mission is stopped (0 = none)')
    ap.add_argument('--quiet', action='store_true', help='do not echo the supervisor log')
    return ap.parse_args(argv)


def _check_args(args):
    if not (args.real_time_factor >= 0):
        raise BringupError(f'--real-time-factor: must be >= 0, got {args.real_time_factor}')
    if args.control_rate and not 1.0 <= args.control_rate <= 1000.0:
        raise BringupError(f'--control-rate: must be in [1, 1000] Hz or 0, got '
                           f'{args.control_rate}')
    if args.tasks < 0:
        raise BringupError(f'--tasks: must be >= 0, got {args.tasks}')
    if not (args.optimizer_wait >= 0):
        raise BringupError(f'--optimizer-wait: must be >= 0, got {args.optimizer_wait}')


def plan(args, prefix, run_dir):
    """(mission, tasks, {node: overrides}) of this run; validates the mission first."""
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.sequencer import mission_tasks

    mission_path = Path(args.mission) if args.mission else (
        prefix / 'share' / PACKAGE / 'config' / 'missions' / 'tidal_turbine.yaml')
    mission_path = mission_path.resolve()
    try:
        mission = load_mission(mission_path)
        tasks = mission_tasks(mission, args.control_rate, args.tasks)
    except ValueError as exc:
        raise BringupError(str(exc)) from None
    vehicle_file = str(Path(mission.vehicle_path).resolve())
    base = mission.vehicle.baseline_configuration
    dt = tasks[0].dt
    rtf = math.inf if args.real_time_factor in (0.0, math.inf) else args.real_time_factor
    overrides = {
        'optimizer': {'vehicle_file': vehicle_file},
        'simulator': {'vehicle_file': vehicle_file, 'mission_file': str(mission_path),
                      'dt': dt, 'real_time_factor': rtf,
                      'current': list(tasks[0].current),
                      'stats_file': str(run_dir / 'loop_stats.json')},
        'controller': {'vehicle_file': vehicle_file, 'kp': list(base.kp),
                       'kd': list(base.kd), 'tracking_point': list(base.tracking_point),
                       'current': list(tasks[0].current)},
        'allocator': {'vehicle_file': vehicle_file},
        'supervisor': {'mission_file': str(mission_path),
                       'control_rate_hz': 1.0 / dt, 'task_count': int(args.tasks),
                       'optimizer_wait': float(args.optimizer_wait),
                       'results_file': str(run_dir / 'results.json')},
    }
    return mission, tasks, overrides


def run(args):
    """Run the mission; return the exit status."""
    _check_args(args)
    prefix = install_prefix()
    stamp = datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ')
    run_dir = Path(args.output).resolve() / stamp
    mission, tasks, overrides = plan(args, prefix, run_dir)
    (run_dir / 'logs').mkdir(parents=True, exist_ok=True)
    (run_dir / 'params').mkdir(exist_ok=True)
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id())
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    names = [n for n in NODES if not (args.no_optimizer and n == 'optimizer')]
    record = not args.no_record and executable(prefix, RECORDER).is_file()
    bag_dir = run_dir / 'bag'
    if record:
        overrides[RECORDER] = {'output': str(bag_dir),
                               'mission_file': overrides['supervisor']['mission_file'],
                               'vehicle_file': overrides['allocator']['vehicle_file']}
        names.insert(0, RECORDER)
    print(f'mission {mission.name}: {len(tasks)} tasks at {1.0 / tasks[0].dt:g} Hz, '
          f'real-time factor {args.real_time_factor:g}, ROS_DOMAIN_ID {env["ROS_DOMAIN_ID"]}, '
          f'run folder {run_dir}' + ('' if record else ' (not recorded)'))
    children = []
    interrupted = []

    def on_signal(signum, _frame):
        interrupted.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    status = 1
    t0 = time.monotonic()
    try:
        for name in names:
            argv = node_command(prefix, name, overrides.get(name, {}),
                                run_dir / 'params' / f'{name}.yaml')
            child = Child(name, argv, env, run_dir / 'logs' / f'{name}.log',
                          echo=(name == 'supervisor' and not args.quiet),
                          ready_marker=READY_MARKERS.get(name))
            children.append(child)
            # The optimizer first, and the loop only once it serves: its first start
            # after a build compiles the rollout (a minute on two cores), which would
            # otherwise leave the vehicle holding station, and the loop short of CPU.
            if not _wait_ready(child, args.optimizer_wait, interrupted):
                print(f'bring-up: {name} not ready after {args.optimizer_wait:g} s; going on '
                      'without waiting', file=sys.stderr)
        supervisor = children[-1]
        while True:
            if interrupted:
                print(f'bring-up: {signal.Signals(interrupted[0]).name}; stopping every node')
                status = 128 + interrupted[0]
                break
            code = supervisor.poll()
            if code is not None:
                status = code
                if code != 0:
                    print(f'bring-up: supervisor exited with status {code}:\n'
                          f'{supervisor.tail()}', file=sys.stderr)
                break
            dead = [c for c in children[:-1] if c.poll() is not None]
            if dead:
                c = dead[0]
                print(f'bring-up: {c.name} died (status {c.poll()}); stopping every node. '
                      f'Its last lines:\n{c.tail()}', file=sys.stderr)
                status = 1
                break
            if args.timeout and time.monotonic() - t0 > args.timeout:
                print(f'bring-up: mission not finished after {args.timeout:g} s; stopping',
                      file=sys.stderr)
                status = 1
                break
            time.sleep(0.1)
    finally:
        stop_all(children)
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - t0
    summary = summarise(mission, tasks, run_dir, wall)
    if summary is not None:
        print(format_table(summary))
    if record and bag_dir.exists():
        try:
            from auv_reconfig.app import report

            report.main([str(bag_dir), '--output', str(run_dir)])
        except Exception as exc:  # noqa: BLE001 - the report must not hide the mission result
            print(f'bring-up: report failed: {exc}', file=sys.stderr)
    return status


# -- the table -------------------------------------------------------------------------
def summarise(mission, tasks, run_dir, wall):
    """Per-task figures of the run with the in-process comparisons; writes summary.json."""
    import numpy as np

    from auv_reconfig.core.configuration import config_from_dict
    from auv_reconfig.core.rollout import Rollout

    try:
        results = json.loads((run_dir / 'results.json').read_text())
    except (OSError, ValueError):
        print('bring-up: the supervisor wrote no results', file=sys.stderr)
        return None
    try:
        loop = json.loads((run_dir / 'loop_stats.json').read_text())
    except (OSError, ValueError):
        loop = None
    vehicle = mission.vehicle
    base = vehicle.baseline_configuration
    rows = []
    for rec, task in zip(results['tasks'], tasks, strict=False):
        row = dict(rec)
        if rec.get('x0') and rec.get('config'):
            cfg = config_from_dict(rec['config'])
            same = Rollout(vehicle, task).run([cfg], x0=np.array(rec['x0']))
            row['inprocess_rms'] = float(same.rms[0])
            row['inprocess_energy'] = float(same.energy[0])
        fixed = Rollout(vehicle, task).run([base])
        row['fixed_rms'] = float(fixed.rms[0])
        row['fixed_energy'] = float(fixed.energy[0])
        rows.append(row)
    summary = {'mission': mission.name, 'control_rate_hz': results.get('control_rate_hz'),
               'exit_code': results.get('exit_code'), 'wall_time': wall, 'loop': loop,
               'supervisor_period_ms': results.get('supervisor_period_ms'),
               'baseline': base.name, 'tasks': rows}
    (run_dir / 'summary.json').write_text(json.dumps(summary, indent=2))
    return summary


def _f(v, fmt):
    return '-' if v is None else format(v, fmt)


def format_table(summary):
    """The per-task table and the loop figures as text."""
    lines = [f"\nmission {summary['mission']} at {summary['control_rate_hz']:g} Hz: "
             f"distributed run vs in-process rollouts (fixed = {summary['baseline']})", '']
    head = (f"{'task':<12} {'configuration (az / el deg)':<44} {'rms m':>7} {'energy J':>9} "
            f"{'same cfg':>8} {'fixed rms':>9} {'fixed J':>9} {'reconf s':>8} {'ok':>3}")
    lines += [head, '-' * len(head)]
    for r in summary['tasks']:
        c = r.get('config') or {}
        cfg = (f"{'/'.join(f'{v:.0f}' for v in c.get('azimuth_deg', []))} / "
               f"{'/'.join(f'{v:.0f}' for v in c.get('elevation_deg', []))}")
        lines.append(
            f"{r['name']:<12} {cfg:<44} {_f(r.get('rms'), '7.4f')} "
            f"{_f(r.get('energy'), '9.1f')} {_f(r.get('inprocess_rms'), '8.4f')} "
            f"{_f(r.get('fixed_rms'), '9.4f')} {_f(r.get('fixed_energy'), '9.1f')} "
            f"{_f(r.get('reconfiguration_wall'), '8.2f')} "
            f"{'yes' if r.get('success') and r.get('completed') else 'no':>3}")
    lines.append('')
    lines.append('rms/energy: this run; same cfg: in-process rollout of the chosen '
                 'configuration from the same initial state; fixed: baseline in-process; '
                 'reconf s: wall s from the optimizer request to the task start')
    for r in summary['tasks']:
        lines.append(f"  {r['name']}: optimizer answer {_f(r.get('latency'), '.2f')} s wall, "
                     f"({_f(r.get('optimizer_sim'), '.2f')} s sim), servos and parameters "
                     f"{_f(r.get('servo_sim'), '.2f')} s sim, task start after "
                     f"{_f(r.get('reconfiguration_sim'), '.2f')} s sim; {r.get('message', '')}")
    loop = summary.get('loop')
    if loop:
        lines.append(
            f"control loop: {loop['steps']} steps, period mean {loop['period']['mean_ms']:.2f} "
            f"ms, p99 {loop['period']['p99_ms']:.2f} ms, latency mean "
            f"{loop['latency']['mean_ms']:.2f} ms p99 {loop['latency']['p99_ms']:.2f} ms, "
            f"missed steps {loop['missed_steps']}, real-time factor {loop['rtf']:.2f}")
    lines.append(f"wall time {summary['wall_time']:.1f} s")
    return '\n'.join(lines)


def main(argv=None):
    """Entry point of ``auv-reconfig mission``; returns the exit status."""
    args = parse_args(sys.argv[1:] if argv is None else list(argv))
    try:
        return run(args)
    except BringupError as exc:
        print(f'auv-reconfig mission: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())

