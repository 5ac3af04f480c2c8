"""``auv-reconfig mission``: the whole mission across the separate node processes.

Starts the suite of ``app.suite.SUITE`` (each node its own process from
``<install>/lib/auv_reconfig/<name>`` with ``--ros-args -r __ns:=/<namespace>
--params-file <share>/config/<name>.yaml`` and this run's overrides), all with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and one ``ROS_DOMAIN_ID`` for the
run, after checking that no other simulator or supervisor is on that domain;
waits for the supervisor to finish the mission; then stops the others.

What the mission cannot lose (simulator, controller, allocator, supervisor)
ends the run when it dies; what it can (optimizer, recorder) is restarted with
back-off while the mission goes on with the configuration it has (a restarted
recorder writes ``bag-<n>``). Ctrl-C or SIGTERM stops everything: each child
runs in its own process group, which gets SIGINT, then SIGTERM, then SIGKILL
after timeouts, so no process is left behind (and a child whose parent dies
gets SIGTERM from the kernel).

The run goes to ``<output>/<UTC timestamp>/`` (and ``<output>/latest`` points at
it): node logs, the run's parameter
overrides per node (``params/``), ``results.json`` (supervisor),
``loop_stats.json`` (simulator; the bring-up adds each node's CPU ms per
control step over the loop, ``app.cpu``), the messages each node published
(``counts/``), ``summary.json`` and, when recorded, ``bag/`` (repaired if a
recorder was killed) plus the report of ``auv-reconfig report``. At the end a
per-task table is printed: configuration chosen, tracking RMS and energy of the
distributed run, the in-process rollout of the same configuration from the
same initial state, the fixed configuration's figures, every reconfiguration's
trigger, answer time, generations and interruption, and the loop's timings.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

from auv_reconfig.app import suite
from auv_reconfig.app.common import Parser, UsageError
from auv_reconfig.app.cpu import LOOP_NODES, CpuMeter
from auv_reconfig.core import defaults
from auv_reconfig.core.files import write_atomic
from auv_reconfig.graph import names

NODES = tuple(n.name for n in suite.SUITE if n.name != names.RECORDER and not n.on_request)
RECORDER = names.RECORDER
PACKAGE = suite.PACKAGE
STOP_TIMEOUTS = (5.0, 3.0, 2.0)  # s after SIGINT, SIGTERM, SIGKILL
LOST = 4  # exit status: the mission flew, but the bag misses messages that were published
CLASH_DISCOVERY = 1.5  # s the domain check listens for other nodes
CLASH_ENDPOINTS = 4.0  # s more, once it saw some, for their publishers to be discovered


class BringupError(Exception):
    """A problem the user can fix; printed as one line."""


# -- locating the install -----------------------------------------------------------
def install_prefix():
    """The prefix holding lib/auv_reconfig/<node> (from AMENT_PREFIX_PATH, else ./install)."""
    candidates = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                  if p]
    candidates.append(Path(__file__).resolve().parents[2] / 'install' / PACKAGE)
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


def node_command(prefix, name, overrides, run_params=None, namespace=names.DEFAULT_NAMESPACE,
                 namespaced_clock=False):
    """Argv of one node: executable, namespace, its params file, then this run's overrides.

    ``namespaced_clock`` remaps ``/clock`` to ``/<namespace>/clock`` (see
    ``names.NAMESPACED_CLOCK``).

    With ``run_params`` (a path) the overrides are written there as a second
    parameter file (a record of the run, and the run folder on every child's
    command line); otherwise they go as ``-p name:=value``.
    """
    argv = [str(executable(prefix, name)), '--ros-args', '-r',
            f'__ns:=/{namespace.strip("/")}', '--params-file', str(params_file(prefix, name))]
    if namespaced_clock:
        argv[2:2] = ['-r', '{}:={}'.format(*names.NAMESPACED_CLOCK)]
    if run_params is not None:
        return argv + ['--params-file', str(suite.write_params(run_params, name, overrides))]
    for key, value in overrides.items():
        argv += ['-p', f'{key}:={_fmt(value)}']
    return argv


def loop_command(prefix, overrides, params_dir, namespace=names.DEFAULT_NAMESPACE,
                 namespaced_clock=False):
    """Argv of the composed loop (``nodes/loop.py``): every member's parameter files.

    ``overrides`` is the run's table ({node: {parameter: value}}); each member's
    overrides are written to ``params_dir/<node>.yaml``, keyed by its node name, so
    each node of the process reads its own.
    """
    argv = None
    for name in names.LOOP_MEMBERS:
        member = node_command(prefix, name, overrides.get(name, {}),
                              Path(params_dir) / f'{name}.yaml', namespace, namespaced_clock)
        if argv is None:
            argv = [str(executable(prefix, names.LOOP)), *member[1:]]
        else:
            argv += member[member.index('--params-file'):]
    return argv


def _fmt(value):
    """A ROS parameter value on the command line (floats always with a point)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return '.inf' if value == float('inf') else repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_fmt(float(v)) for v in value) + ']'
    return str(value)


def domain_clash(domain, namespace, clock=names.CLOCK, wait=CLASH_DISCOVERY):
    """What already runs on ``domain`` that this vehicle's suite would clash with.

    A simulator or supervisor in ``namespace`` (their topics would mix), or any
    publisher of ``clock``, the fully qualified clock topic this suite would use
    (two sim clocks on one topic). Returns a list of descriptions (empty: free).
    """
    import rclpy

    ns = '/' + namespace.strip('/')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(domain))
    try:
        node = rclpy.create_node('auv_reconfig_domain_check', context=ctx,
                                 enable_rosout=False, start_parameter_services=False)
        end = time.monotonic() + wait
        found = []
        extended = False
        while time.monotonic() < end:
            nodes = [(n, other) for n, other in node.get_node_names_and_namespaces()
                     if n != 'auv_reconfig_domain_check']
            if nodes and not extended:
                # Someone is there: give its topics (discovered after its nodes) time too.
                extended = True
                end = max(end, time.monotonic() + CLASH_ENDPOINTS)
            found = [f'{ns}/{n}' for n, other in nodes
                     if n in (names.SIMULATOR, names.SUPERVISOR) and other == ns]
            found += [f'{i.node_namespace.rstrip("/")}/{i.node_name} publishing {clock}'
                      for i in node.get_publishers_info_by_topic(clock)]
            if found:
                break
            time.sleep(0.1)
        node.destroy_node()
        return sorted(set(found))
    finally:
        rclpy.try_shutdown(context=ctx)


# -- processes ------------------------------------------------------------------------
# SIGTERM to a child if the bring-up itself dies (even by SIGKILL). Set by an exec
# shim rather than preexec_fn, which is unsafe while the log-pump threads run.
_PDEATHSIG = ['setpriv', '--pdeathsig', 'TERM', '--'] if shutil.which('setpriv') else []


class Child:
    """One node process in its own process group, its output in a log file."""

    def __init__(self, name, argv, env, log_path, echo=None, ready_marker=None):
        """``echo``: a predicate of the output lines also written to stdout (None: none)."""
        self.name = name
        self.log_path = log_path
        self.ready = threading.Event()
        self._marker = ready_marker
        if ready_marker is None:
            self.ready.set()
        self._log = open(log_path, 'a', encoding='utf-8')  # noqa: SIM115 - closed in close()
        self.started = time.monotonic()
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
            if echo and echo(line):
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
    """Stop every node: the publishers first, the recorder last (so it has all they sent).

    Each in turn gets SIGINT, then SIGTERM, then SIGKILL while it still runs.
    """
    first = [c for c in children if c.name != RECORDER]
    for group in (first, [c for c in children if c.name == RECORDER]):
        _signal_ladder(group)
    for c in children:
        # The leader may be gone while others of its group linger: make sure.
        c.signal_group(signal.SIGKILL)
        try:
            c.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            pass
        c.close()


def _signal_ladder(children):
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


def _wait_ready(child, timeout, interrupted):
    """Wait until ``child`` is ready, dies, the user interrupts, or ``timeout`` s pass."""
    end = time.monotonic() + timeout
    while not child.ready.wait(0.1):
        if child.poll() is not None or interrupted or time.monotonic() > end:
            return child.ready.is_set() or child.poll() is not None or bool(interrupted)
    return True


# -- options ----------------------------------------------------------------------------
def parse_args(argv):
    """Command-line options of ``auv-reconfig mission``; UsageError (one line) if bad."""
    ap = Parser(prog='auv-reconfig mission', description=__doc__.split('\n\n')[0])
    ap.add_argument('--mission', default=None, help='mission YAML (default: the installed '
                    f'{defaults.MISSION})')
    ap.add_argument('--plan', default=None, metavar='FILE', help='the mission plan to fly '
                    '(default: the mission\'s own, written by auv-reconfig plan)')
    ap.add_argument('--real-time-factor', type=float, default=defaults.REAL_TIME_FACTOR,
                    help='sim s per wall s at most; 0 or inf = as fast as possible (default '
                    f'{defaults.REAL_TIME_FACTOR:g})')
    ap.add_argument('--control-rate', type=float, default=defaults.CONTROL_RATE_HZ,
                    help='control and simulation rate, Hz (default '
                    f'{defaults.CONTROL_RATE_HZ:g}; 0 = the mission file\'s)')
    ap.add_argument('--tasks', type=int, default=0, help='fly only the first N tasks (0 = all): '
                    '--tasks 1 tries the suite in about a minute')
    ap.add_argument('--namespace', default=names.DEFAULT_NAMESPACE,
                    help=f'namespace of the vehicle\'s nodes (default {names.DEFAULT_NAMESPACE})')
    ap.add_argument('--namespaced-clock', action='store_true',
                    help='run on /<namespace>/clock instead of /clock (for a second vehicle '
                    'with its own simulator on the same domain)')
    ap.add_argument('--output', default='runs', help='directory for the run folder (default '
                    'runs/)')
    ap.add_argument('--no-record', action='store_true', help='do not start the recorder')
    ap.add_argument('--composed', action='store_true',
                    help='run the loop\'s four nodes (simulator, controller, allocator, '
                    'supervisor) in one process, the loop executable: the same nodes and '
                    'topics, handed over within the process, for under half the loop\'s CPU')
    ap.add_argument('--optimizer-wait', type=float, default=120.0,
                    help='wall s the bring-up waits for the optimizer to serve before it starts '
                    'the loop (its first start after a build loads the compiled rollout)')
    ap.add_argument('--no-optimizer', action='store_true',
                    help='do not start the optimizer: the mission flies the plan as it is')
    ap.add_argument('--no-lookahead', action='store_true',
                    help='no live refinements: fly the plan as it is (the optimizer still '
                    'runs, e.g. for requests of your own)')
    ap.add_argument('--perturb', default=None, metavar='SPEC',
                    help='fly a truth plant that differs from the controller\'s model: seed=N '
                    '(drawn from the vehicle\'s uncertainty block) or factors, e.g. '
                    'added_mass=1.2,damping=0.8,current_error=0.1:0:0[,noise]')
    ap.add_argument('--fault', action='append', default=[], metavar='SPEC',
                    help='inject a thruster fault: <thruster>[=<kind>[:<value>]]@<task>:<s>, '
                    'e.g. bow_vertical@survey:20 (repeatable)')
    ap.add_argument('--timeout', type=float, default=0.0,
                    help='wall s after which the mission is stopped (0 = none)')
    ap.add_argument('--quiet', action='store_true', help='do not echo the supervisor log')
    ap.add_argument('--live', action='store_true',
                    help='serve the suite\'s topics to Foxglove or Lichtblick on '
                    f'ws://localhost:{suite.LIVE_PORT} (the live node; bound to 127.0.0.1)')
    ap.add_argument('--live-port', type=int, default=suite.LIVE_PORT,
                    help=f'TCP port of the live view (default {suite.LIVE_PORT}; 0 = any free '
                    'port, printed in logs/live.log)')
    ap.add_argument('--no-animation', action='store_true',
                    help='the report without its animation (animation.gif, scene.png)')
    ap.add_argument('--visualization-rate', type=float, default=None, metavar='HZ',
                    help='wall Hz of the simulator\'s and the supervisor\'s markers (default '
                    'their config files\' 4; 0 = none)')
    return ap.parse_args(argv)


def _check_args(args):
    if not (args.real_time_factor >= 0):
        raise BringupError(f'--real-time-factor: must be >= 0, got {args.real_time_factor}')
    if args.control_rate and not 1.0 <= args.control_rate <= 1000.0:
        raise BringupError(f'--control-rate: must be in [1, 1000] Hz or 0, got '
                           f'{args.control_rate}')
    if args.tasks < 0:
        raise BringupError(f'--tasks: must be >= 0, got {args.tasks}')
    if not (0 <= args.optimizer_wait <= 3600):
        raise BringupError(f'--optimizer-wait: must be in [0, 3600] s, got {args.optimizer_wait}')
    if not (args.timeout >= 0):
        raise BringupError(f'--timeout: must be >= 0 s, got {args.timeout}')
    if not 0 <= args.live_port <= 65535:
        raise BringupError(f'--live-port: must be in [0, 65535], got {args.live_port}')
    ns = args.namespace.strip('/')
    if not ns or not all(p and (p[0].isalpha() or p[0] == '_')
                         and all(c.isalnum() or c == '_' for c in p) for p in ns.split('/')):
        raise BringupError(f'--namespace: must be a ROS namespace (letters, digits, _), got '
                           f'{args.namespace!r}')


def prepare(args, prefix, run_dir):
    """(mission, tasks, plan path, truth, {node: overrides}) of this run; inputs checked first.

    ``truth``: the ``--perturb`` Perturbation of the plant, or None.

    The plan must be the mission's (``core.plan.load_plan``): a plan for another
    mission, vehicle or budget, or one missing an entry, is refused in one line
    before anything starts.
    """
    from auv_reconfig.core.faults import check_schedule, parse_fault_spec
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.plan import default_plan_path, load_plan
    from auv_reconfig.core.policy import mission_tasks
    from auv_reconfig.core.uncertainty import parse_perturbation, simulator_parameters

    mission_path = Path(args.mission) if args.mission else (
        prefix / 'share' / PACKAGE / defaults.MISSION)
    mission_path = mission_path.resolve()
    try:
        mission = load_mission(mission_path)
        tasks = mission_tasks(mission, args.control_rate, args.tasks)
        truth = parse_perturbation(args.perturb, mission.vehicle) if args.perturb else None
        perturbation = simulator_parameters(truth) if truth is not None else None
        for spec in args.fault:
            check_schedule(parse_fault_spec(spec, mission.vehicle.thrusters), tasks)
        plan_path = Path(args.plan).resolve() if args.plan else default_plan_path(mission)
        if not plan_path.exists():
            raise BringupError(f'{plan_path}: no plan for mission {mission.name} yet: compute '
                               f'it with auv-reconfig plan --mission {mission_path}')
        departure = load_plan(plan_path, mission).configuration(tasks[0].name)
    except ValueError as exc:
        raise BringupError(str(exc)) from None
    overrides = suite.overrides(
        str(mission_path), str(Path(mission.vehicle_path).resolve()), 1.0 / tasks[0].dt,
        args.real_time_factor, run_dir, record=not args.no_record, task_count=args.tasks,
        base=departure, current=tasks[0].current,
        perturbation=perturbation, faults=args.fault, lookahead=not args.no_lookahead,
        plan_file=str(plan_path), live_port=args.live_port,
        departure=str(run_dir / 'departure.yaml'))
    if args.visualization_rate is not None:
        for name in (names.SIMULATOR, names.SUPERVISOR):
            overrides[name]['visualization_rate_hz'] = float(args.visualization_rate)
    check_overrides(overrides)
    return mission, tasks, plan_path, truth, overrides


def check_overrides(overrides):
    """Each node's overrides by that node's own parameter rules (``ros.params.problem``).

    An option the bring-up passes on (``--control-rate`` is the supervisor's
    ``control_rate_hz``) is then refused here in one line, not by a node dying
    at start-up after the others were started.
    """
    import importlib

    from auv_reconfig.graph.params import problem

    for name, values in overrides.items():
        rules = {p.name: p for p in getattr(
            importlib.import_module(f'auv_reconfig.nodes.{name}'), 'PARAMS', ())}
        for key, value in values.items():
            why = problem(rules[key], value) if key in rules else None
            if why:
                raise BringupError(f'{name}: {why}')


# -- the run ----------------------------------------------------------------------------
def _echoed(name):
    """Which of node ``name``'s output lines the bring-up echoes: the supervisor's (None)."""
    if name == names.SUPERVISOR:
        return lambda line: True
    if name == names.LOOP:  # its supervisor's log lines, and anything not a log line
        return lambda line: f'{names.SUPERVISOR}]' in line or not line.startswith('[')
    return None


def _holding_supervisor(name):
    """How the bring-up names the process holding the supervisor: itself or the loop."""
    return 'loop process (the supervisor\'s)' if name == names.LOOP else name


class Suite:
    """The run's node processes: start, watch, respawn the non-essential ones, stop."""

    def __init__(self, prefix, overrides, env, run_dir, namespace, echo, namespaced_clock=False):
        self.prefix, self.overrides, self.env = prefix, overrides, env
        self.run_dir, self.namespace, self.echo = run_dir, namespace, echo
        self.namespaced_clock = namespaced_clock
        self.children = {}  # name -> Child (the live one)
        self.dead = []  # Child objects that ended (for stop_all's bookkeeping)
        self.restarts = {}  # name -> count
        self.due = {}  # name -> monotonic time of the next restart
        self.events = []  # what happened to non-essential nodes

    def start(self, name, restart=0):
        """Start node ``name`` (the ``restart``-th restart of it)."""
        overrides = dict(self.overrides.get(name, {}))
        if name == RECORDER and restart:
            overrides['output'] = str(self.run_dir / f'bag-{restart + 1}')
        if name == names.LOOP:
            argv = loop_command(self.prefix, self.overrides, self.run_dir / 'params',
                                self.namespace, self.namespaced_clock)
        else:
            argv = node_command(self.prefix, name, overrides,
                                self.run_dir / 'params' / f'{name}.yaml', self.namespace,
                                self.namespaced_clock)
        child = Child(name, argv, self.env, self.run_dir / 'logs' / f'{name}.log',
                      echo=_echoed(name) if self.echo else None,
                      ready_marker=suite.spec(name).ready_marker)
        self.children[name] = child
        return child

    def watch(self, now):
        """Respawn what died and may be restarted; return an essential node that died."""
        for name, child in list(self.children.items()):
            code = child.poll()
            if code is None:
                continue
            spec = suite.spec(name)
            if spec.essential:
                return child
            del self.children[name]
            self.dead.append(child)
            n = self.restarts.get(name, 0)
            delay = suite.RESPAWN_DELAYS[min(n, len(suite.RESPAWN_DELAYS) - 1)]
            self.due[name] = now + delay
            self.events.append({'node': name, 'event': 'died', 'status': code,
                                'restart_in_s': delay})
            print(f'bring-up: {name} died (status {code}); the mission goes on without it, '
                  f'restarting it in {delay:g} s. Its last lines:\n{child.tail()}',
                  file=sys.stderr)
        for name, when in list(self.due.items()):
            if now >= when:
                del self.due[name]
                self.restarts[name] = self.restarts.get(name, 0) + 1
                self.start(name, self.restarts[name])
                self.events.append({'node': name, 'event': 'restarted',
                                    'restart': self.restarts[name]})
                print(f'bring-up: {name} restarted ({self.restarts[name]})', file=sys.stderr)
        return None

    def all(self):
        """Every child process ever started."""
        return self.dead + list(self.children.values())

    def running(self):
        """(name, pid) of every live child."""
        return [(name, c.proc.pid) for name, c in self.children.items() if c.poll() is None]


def run(args):
    """Run the mission; return the exit status."""
    _check_args(args)
    t_start = time.monotonic()  # --timeout counts from here: the start-up is part of it
    prefix = install_prefix()
    stamp = datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ')
    run_dir = Path(args.output).resolve() / stamp
    mission, tasks, plan_path, truth, overrides = prepare(args, prefix, run_dir)
    check_output(Path(args.output), suite.expected_bag_bytes(tasks) if not args.no_record
                 else 1 << 20)
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id())
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env.update(suite.dds_environment(prefix / 'share' / PACKAGE, env))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # the domain check's own node
    ns = args.namespace.strip('/')
    clock = f'/{ns}/clock' if args.namespaced_clock else names.CLOCK
    try:
        claims = suite.claim(env['ROS_DOMAIN_ID'], ns, clock)  # noqa: F841 - held until exit
    except suite.ClaimError as exc:
        raise BringupError(str(exc)) from None
    clash = domain_clash(env['ROS_DOMAIN_ID'], ns, clock)
    if clash:
        raise BringupError(f'ROS domain {env["ROS_DOMAIN_ID"]} is in use ({", ".join(clash)}): '
                           'refusing to start a second mission on it (set '
                           'AUV_RECONFIG_DOMAIN_ID to a free domain, or use another '
                           '--namespace with --namespaced-clock)')
    (run_dir / 'logs').mkdir(parents=True, exist_ok=True)
    (run_dir / 'params').mkdir(exist_ok=True)
    _point_latest(run_dir)
    # The vehicle leaves with the plan's first configuration (the overrides name the file).
    from auv_reconfig.core.plan import load_plan

    plan = load_plan(plan_path, mission)
    suite.departure_file(run_dir, mission.vehicle, plan.configuration(tasks[0].name))
    record = not args.no_record and executable(prefix, RECORDER).is_file()
    order = [n.name for n in suite.SUITE
             if not ((n.name == names.OPTIMIZER and args.no_optimizer)
                     or (n.name == RECORDER and not record)
                     or (n.on_request and not (n.name == names.LIVE and args.live)))]
    if args.composed:  # the loop executable in place of its four members
        first = order.index(names.LOOP_MEMBERS[0])
        order = [n for n in order if n not in names.LOOP_MEMBERS]
        order.insert(first, names.LOOP)
    if not record:
        overrides[names.SUPERVISOR]['wait_for_recorder'] = False
    elif args.composed:  # the loop's per-step topics reach the recorder in its batches
        overrides[RECORDER]['batched'] = True
    print(f'mission {mission.name}: {len(tasks)} tasks at {1.0 / tasks[0].dt:g} Hz, '
          f'real-time factor {args.real_time_factor:g}, plan {plan_path}, namespace '
          f'/{args.namespace.strip("/")}, ROS_DOMAIN_ID {env["ROS_DOMAIN_ID"]}, run folder '
          f'{run_dir}' + ('' if record else ' (not recorded)'))
    nodes = Suite(prefix, overrides, env, run_dir, args.namespace, echo=not args.quiet,
                  namespaced_clock=args.namespaced_clock)
    interrupted = []

    def on_signal(signum, _frame):
        interrupted.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    cpu = CpuMeter()
    status = 1
    t0 = time.monotonic()
    try:
        for name in order:
            child = nodes.start(name)
            # The optimizer first, and the loop only once it serves: its first start
            # after a build compiles the rollout (a minute on two cores), which would
            # otherwise leave the vehicle holding station, and the loop short of CPU.
            wait = args.optimizer_wait
            if args.timeout:
                wait = max(0.0, min(wait, args.timeout - (time.monotonic() - t_start)))
            if not _wait_ready(child, wait, interrupted):
                print(f'bring-up: {name} not ready after {args.optimizer_wait:g} s; going on '
                      'without waiting', file=sys.stderr)
        # The process whose exit is the mission's end (the composed loop holds the supervisor).
        supervisor = nodes.children[names.LOOP if args.composed else names.SUPERVISOR]
        while True:
            if interrupted:
                print(f'bring-up: {signal.Signals(interrupted[0]).name}; stopping every node')
                status = 128 + interrupted[0]
                break
            code = supervisor.poll()
            if code is not None:
                status = code
                if code < 0:  # killed by a signal: the mission did not end, it failed
                    status = 1
                    print(f'bring-up: the {_holding_supervisor(supervisor.name)} was killed by '
                          f'{signal.Signals(-code).name}:\n{supervisor.tail()}',
                          file=sys.stderr)
                elif code not in (0, 3):
                    print(f'bring-up: {_holding_supervisor(supervisor.name)} exited with status '
                          f'{code}:\n'
                          f'{supervisor.tail()}', file=sys.stderr)
                break
            dead = nodes.watch(time.monotonic())
            if dead is not None:
                print(f'bring-up: {dead.name} died (status {dead.poll()}); stopping every '
                      f'node. Its last lines:\n{dead.tail()}', file=sys.stderr)
                status = 1
                break
            if args.timeout and time.monotonic() - t_start > args.timeout:
                print(f'bring-up: mission not finished after {args.timeout:g} s; stopping',
                      file=sys.stderr)
                status = 1
                break
            cpu.sample(nodes.running(), time.monotonic())
            time.sleep(0.1)
    finally:
        stop_all(nodes.all())
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - t0
    bags = repair_bags(run_dir) if record else []
    summary = summarise(mission, tasks, run_dir, wall, nodes.events, bags, truth, cpu)
    if summary is not None:
        print(format_table(summary))
        lost = {t: c for t, c in (summary.get('messages') or {}).items()
                if c['recorded'] < c['published']}
        if lost and status in (0, 3):
            status = LOST
            missing = sum(c['published'] - c['recorded'] for c in lost.values())
            print(f'bring-up: the bag is missing {missing} published messages on {len(lost)} '
                  f'topics (exit status {LOST})', file=sys.stderr)
    if bags:
        try:
            from auv_reconfig.app import report

            report.main([*(str(b) for b in bags), '--output', str(run_dir),
                         *(['--no-animation'] if args.no_animation else [])])
        except Exception as exc:  # noqa: BLE001 - the report must not hide the mission result
            print(f'bring-up: report failed: {exc}', file=sys.stderr)
    return status


def _point_latest(run_dir):
    """``<output>/latest`` -> this run's folder (replaced atomically; best effort)."""
    link = run_dir.parent / 'latest'
    tmp = run_dir.parent / f'.latest.{os.getpid()}'
    try:
        if tmp.is_symlink():
            tmp.unlink()
        tmp.symlink_to(run_dir.name)
        os.replace(tmp, link)
    except OSError:
        pass  # a folder named latest of the user's own, or a file system without links


def check_output(output, need):
    """Refuse, in one line, an output folder that cannot hold the run (BringupError).

    It must be (or be creatable as) a writable directory with ``need`` bytes free,
    and 64 MB more for the logs and a margin.
    """
    import shutil as _shutil
    import tempfile

    output = Path(output)
    try:
        output.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BringupError(f'--output: cannot create {output} ({exc.strerror or exc})') \
            from None
    if not output.is_dir():
        raise BringupError(f'--output: {output} is not a directory')
    try:
        with tempfile.NamedTemporaryFile(dir=output, prefix='.write-check-'):
            pass
    except OSError as exc:
        raise BringupError(f'--output: cannot write in {output} ({exc.strerror or exc})') \
            from None
    free = _shutil.disk_usage(output).free
    want = need + (64 << 20)
    if free < want:
        raise BringupError(f'--output: {output} has {free / 2**20:.0f} MB free; this run needs '
                           f'about {want / 2**20:.0f} MB (its bag and logs)')


def repair_bags(run_dir):
    """The run's bag directories, each repaired when its recorder was killed."""
    from auv_reconfig.recording import BagError, BagReader, repair

    out = []
    for bag in sorted(run_dir.glob('bag*'), key=lambda p: (len(p.name), p.name)):
        try:
            if BagReader(bag).recovered:
                fixed = repair(bag)
                print(f'bring-up: {bag.name} was cut short (recorder killed): repaired, '
                      f'{fixed["messages"]} messages kept')
        except BagError as exc:
            print(f'bring-up: {bag.name}: {exc}', file=sys.stderr)
            continue
        out.append(bag)
    return out


# -- the table -------------------------------------------------------------------------
def message_counts(run_dir, bags):
    """Per topic: messages the nodes published and messages in the run's bag(s)."""
    from auv_reconfig.recording import BagReader

    published = {}
    for path in sorted((run_dir / 'counts').glob('*.json')):
        try:
            for topic, n in json.loads(path.read_text()).items():
                published[topic] = published.get(topic, 0) + int(n)
        except (OSError, ValueError):
            continue
    recorded = {}
    for bag in bags:
        for topic, info in BagReader(bag).topics.items():
            recorded[topic] = recorded.get(topic, 0) + info.count
    return {t: {'published': published.get(t, 0), 'recorded': recorded.get(t, 0)}
            for t in sorted(set(published) | set(recorded))}


def summarise(mission, tasks, run_dir, wall, events=(), bags=(), perturbation=None,
              cpu=None):
    """Per-task figures of the run with the in-process comparisons; writes summary.json.

    Without the supervisor's results (an interrupted run) summary.json still holds
    the loop statistics, the node events and the message counts, with no tasks and
    no verdict, and None is returned.

    The comparison flies each task's configuration in-process from the state, the
    integral and the thrust the task started with, with the controller's current
    estimate the task flew with and the run's truth plant (``perturbation``).
    With ``cpu`` (a ``CpuMeter`` of the run) the loop statistics gain each node's
    CPU ms per control step over the loop's window (``loop_stats.json`` rewritten).
    """
    import numpy as np

    from auv_reconfig.core.configuration import config_from_dict
    from auv_reconfig.core.flight import refly
    from auv_reconfig.core.rollout import Rollout

    try:
        results = json.loads((run_dir / 'results.json').read_text())
    except (OSError, ValueError):  # interrupted, or the supervisor died: the rest is kept
        print('bring-up: the supervisor wrote no results', file=sys.stderr)
        results = None
    try:
        loop = json.loads((run_dir / 'loop_stats.json').read_text())
    except (OSError, ValueError):
        loop = None
    if loop is not None and cpu is not None:
        start, end = loop.get('wall_window') or (None, None)
        loop['cpu_ms_per_step'] = cpu.per_step(start, end, loop.get('steps'))
        write_atomic(run_dir / 'loop_stats.json', json.dumps(loop, indent=2))
    vehicle = mission.vehicle
    base = vehicle.baseline_configuration
    rows = []
    for rec, task in zip((results or {}).get('tasks', []), tasks, strict=False):
        row = dict(rec)
        if rec.get('x0') and rec.get('config') and not rec.get('faults'):
            cfg = config_from_dict(rec['config'])
            w0 = np.array(rec['w0']) if rec.get('w0') else None
            thrust0 = np.array(rec['thrust0']) if rec.get('thrust0') else None
            same = refly(vehicle, task, cfg, rec['x0'], w0, thrust0, rec.get('current'),
                         perturbation)
            row['inprocess_rms'] = float(same.rms[0])
            row['inprocess_energy'] = float(same.energy[0])
        fixed = Rollout(vehicle, task).run([base])
        row['fixed_rms'] = float(fixed.rms[0])
        row['fixed_energy'] = float(fixed.energy[0])
        rows.append(row)
    counts = message_counts(run_dir, bags) if bags else {}
    written = results is not None
    results = results or {'message': 'the supervisor wrote no results'}
    summary = {'mission': mission.name, 'control_rate_hz': results.get('control_rate_hz'),
               'exit_code': results.get('exit_code'), 'message': results.get('message'),
               'verdict': results.get('verdict'), 'reasons': results.get('reasons', []),
               'plan_file': results.get('plan_file'),
               'wall_time': wall, 'loop': loop,
               'supervisor_period_ms': results.get('supervisor_period_ms'),
               'baseline': base.name, 'tasks': rows,
               'reconfigurations': results.get('reconfigurations', []),
               'faults': results.get('faults', []), 'node_events': list(events),
               'messages': counts}
    write_atomic(run_dir / 'summary.json', json.dumps(summary, indent=2))
    return summary if written else None


def _f(v, fmt):
    return '-' if v is None else format(v, fmt)


def format_table(summary):
    """The per-task table, the decisions and the loop figures as text."""
    lines = [f"\nmission {summary['mission']} at {summary['control_rate_hz']:g} Hz: "
             f"distributed run vs in-process rollouts (fixed = {summary['baseline']})", '']
    head = (f"{'task':<12} {'flew':<12} {'configuration (az / el deg)':<34} {'rms cm':>7} "
            f"{'tol cm':>6} {'energy J':>9} {'same cfg':>8} {'fixed cm':>8} {'start s':>7}")
    lines += [head, '-' * len(head)]
    for r in summary['tasks']:
        c = r.get('config') or {}
        cfg = (f"{'/'.join(f'{v:.0f}' for v in c.get('azimuth_deg', []))} / "
               f"{'/'.join(f'{v:.0f}' for v in c.get('elevation_deg', []))}")
        cm = (lambda v: None if v is None else 100.0 * v)  # noqa: E731
        lines.append(
            f"{r['name']:<12} {r.get('source', '-'):<12} {cfg:<34} {_f(cm(r.get('rms')), '7.2f')} "
            f"{_f(cm(r.get('tolerance')), '6.1f')} {_f(r.get('energy'), '9.1f')} "
            f"{_f(cm(r.get('inprocess_rms')), '8.2f')} {_f(cm(r.get('fixed_rms')), '8.1f')} "
            f"{_f(r.get('reconfiguration_sim'), '7.2f')}"
            + ('' if r.get('completed') else '  (not completed)'))
    lines.append('')
    lines.append('flew: the plan\'s configuration, a refinement that beat it on the same '
                 'plants, or the plan\'s contingency for a thruster fault; same cfg: in-process '
                 'rollout of it from the same initial state (tasks without faults); fixed: the '
                 'baseline in-process; start: sim s from the task change (the first: the '
                 'mission start) to the task flying')
    lines.append('')
    head = (f"{'task':<12} {'decision':<12} {'flies':<12} {'answer s':>8} {'generations':>11} "
            f"{'plan J':>8} {'refined J':>9}")
    lines += ['decisions (answer: wall s from request; J: objectives on the same plants at the '
              'flying rate)', head, '-' * len(head)]
    for e in summary.get('reconfigurations', []):
        o = e.get('optimizer') or {}
        lines.append(f"{e['task']:<12} {e['trigger']:<12} {e.get('source', '-'):<12} "
                     f"{_f(e.get('latency'), '8.2f')} {o.get('generations', '-'):>11} "
                     f"{_f(e.get('baseline_score'), '8.4f')} {_f(e.get('refined_score'), '9.4f')}"
                     + (f"  {e.get('message', '')}" if e['trigger'] != 'task_change' else ''))
    for f in summary.get('faults', []):
        extra = (f", contingency applied {f['steps_to_apply']} control steps after the "
                 "detection" if 'steps_to_apply' in f else '')
        lines.append(f"fault {f['event']} at t = {f['t']:.2f} s: {f['fault']}{extra}")
    for ev in summary.get('node_events', []):
        lines.append(f"node {ev['node']} {ev['event']}" + (f" (status {ev['status']})"
                                                            if 'status' in ev else ''))
    loop = summary.get('loop')
    if loop:
        lines.append(
            f"control loop: {loop['steps']} steps, period mean {loop['period']['mean_ms']:.2f} "
            f"ms, p99 {loop['period']['p99_ms']:.2f} ms, latency mean "
            f"{loop['latency']['mean_ms']:.2f} ms p99 {loop['latency']['p99_ms']:.2f} ms, "
            f"missed steps {loop['missed_steps']}, real-time factor {loop['rtf']:.2f}"
            + _cpu_text(loop.get('cpu_ms_per_step')))
    counts = summary.get('messages') or {}
    if counts:
        lost = {t: c for t, c in counts.items() if c['recorded'] < c['published']}
        total = sum(c['published'] for c in counts.values())
        lines.append(f"recorded {sum(c['recorded'] for c in counts.values())} of {total} "
                     f"messages published on {len(counts)} topics"
                     + ('' if not lost else '; short: ' + ', '.join(
                         f"{t} {c['recorded']}/{c['published']}" for t, c in lost.items())))
    verdict = summary.get('verdict') or '-'
    lines.append(f"verdict: {verdict}: {summary.get('message') or ''}; wall time "
                 f"{summary['wall_time']:.1f} s")
    return '\n'.join(lines)


def _cpu_text(cpu):
    """', CPU x ms per step (node a, ...)' of the loop's nodes, or '' when not measured."""
    if not cpu or 'loop_total' not in cpu:
        return ''
    parts = ', '.join(f'{k} {v:.2f}' for k, v in cpu.items() if k in LOOP_NODES)
    search = f"; the optimizer's {cpu['optimizer']:.2f} apart" if 'optimizer' in cpu else ''
    return f", CPU {cpu['loop_total']:.2f} ms per step ({parts}{search})"


def main(argv=None):
    """Entry point of ``auv-reconfig mission``; returns the exit status."""
    try:
        args = parse_args(sys.argv[1:] if argv is None else list(argv))
        return run(args)
    except (BringupError, UsageError) as exc:
        print(f'auv-reconfig mission: {exc}', file=sys.stderr)
        return 2
