"""The node suite of one vehicle, described once: the bring-up and the launch file read it.

Which executables run, in which order, which of them the mission cannot lose
(``essential``: its death ends the run) and which it can (restarted with
back-off, like ``launch_ros``' ``respawn``), how each says it is ready, and
every node's parameter overrides for a run. ``auv-reconfig mission``
(``app/mission.py``) and ``launch/mission.launch.py`` both build their node list
from ``SUITE`` and ``overrides``, so they cannot drift. Pure Python: importable
without rclpy or launch.
"""

import fcntl
import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from auv_reconfig.graph import names

PACKAGE = 'auv_reconfig'


@dataclass(frozen=True)
class NodeSpec:
    """One node of the suite: executable = node name = module under ``auv_reconfig.nodes``."""

    name: str
    essential: bool = True
    respawn: bool = False
    ready_marker: str = None  # a log line showing it is ready (the next waits for it)
    sim_time: bool = True
    on_request: bool = False  # started only when asked (the live view: --live, live:=true)


SUITE = (
    NodeSpec(names.LIVE, essential=False, respawn=True, ready_marker='serving ws://',
             sim_time=False, on_request=True),
    NodeSpec(names.RECORDER, essential=False, respawn=True, ready_marker='recording ',
             sim_time=False),
    NodeSpec(names.OPTIMIZER, essential=False, respawn=True, ready_marker='serving '),
    NodeSpec(names.SIMULATOR, sim_time=False),
    NodeSpec(names.CONTROLLER),
    NodeSpec(names.ALLOCATOR),
    NodeSpec(names.SUPERVISOR),
)
# The loop's four nodes in one process (``auv-reconfig mission --composed``), started in
# their place: essential, as each of them is.
COMPOSED = NodeSpec(names.LOOP)
LIVE_HOST, LIVE_PORT = '127.0.0.1', 8765  # the live view: ws://localhost:8765, this machine only
RESPAWN_DELAYS = (1.0, 2.0, 4.0, 8.0, 15.0, 30.0)  # s before the 1st, 2nd, ... restart

DDS_PROFILE = ('config', 'fastdds.xml')  # under share/<package>: the suite's Fast DDS defaults
DDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def dds_environment(share_dir, environ):
    """Variables that give the nodes the suite's Fast DDS profile (see config/fastdds.xml).

    Empty when the environment already names a profile file (the user's wins) or the
    installed share folder ``share_dir`` has none.
    """
    path = Path(share_dir).joinpath(*DDS_PROFILE)
    if any(environ.get(v) for v in DDS_PROFILE_VARIABLES) or not path.is_file():
        return {}
    return {DDS_PROFILE_VARIABLES[0]: str(path)}


def spec(name):
    """The NodeSpec called ``name``."""
    for s in (*SUITE, COMPOSED):
        if s.name == name:
            return s
    raise KeyError(name)


def overrides(mission_file, vehicle_file, control_rate_hz, real_time_factor, output_dir,
              record=True, task_count=0, base=None, current=(0.0, 0.0, 0.0), perturbation=None,
              faults=(), lookahead=True, plan_file='', live_port=LIVE_PORT, departure=''):
    """{node name: {parameter: value}} of one run of the suite.

    ``mission_file`` and ``vehicle_file`` are absolute paths, ``output_dir`` the
    run's folder (the bag, results, loop statistics and message counts go
    there); ``base`` the configuration flown before the first answer (its gains
    go to the controller), ``current`` the first task's planned current,
    ``perturbation`` simulator parameters of the truth plant (``truth_*``,
    ``perturbation_seed``, ``sensor_noise`` ...), ``faults`` specs for the
    supervisor's ``faults`` parameter, ``plan_file`` the mission plan ('' the
    mission's own), ``live_port`` the live view's port (its server binds 127.0.0.1),
    ``departure`` a configuration YAML (``departure_file``) the vehicle starts with:
    its servos at those angles (simulator), the supervisor flying it until the first
    task's is applied ('' the vehicle's baseline).
    """
    out = Path(output_dir)
    dt = 1.0 / float(control_rate_hz)
    rtf = math.inf if real_time_factor in (0.0, math.inf) else float(real_time_factor)
    counts = {n.name: str(out / 'counts' / f'{n.name}.json') for n in SUITE}
    table = {
        names.RECORDER: {'output': str(out / 'bag'), 'mission_file': mission_file,
                         'vehicle_file': vehicle_file},
        names.LIVE: {'host': LIVE_HOST, 'port': int(live_port)},
        names.OPTIMIZER: {'vehicle_file': vehicle_file},
        names.SIMULATOR: {'vehicle_file': vehicle_file, 'mission_file': mission_file, 'dt': dt,
                          'initial_configuration': str(departure),
                          'real_time_factor': rtf, 'current': [float(v) for v in current],
                          'stats_file': str(out / 'loop_stats.json'),
                          'wait_for_recorder': bool(record),
                          **(perturbation or {})},
        names.CONTROLLER: {'vehicle_file': vehicle_file,
                           'current': [float(v) for v in current],
                           **({} if base is None else {
                               'kp': [float(v) for v in base.kp],
                               'kd': [float(v) for v in base.kd],
                               'ki': [float(v) for v in base.ki],
                               'tracking_point': [float(v) for v in base.tracking_point]})},
        names.ALLOCATOR: {'vehicle_file': vehicle_file},
        names.SUPERVISOR: {'mission_file': mission_file, 'vehicle_file': vehicle_file,
                           'plan_file': str(plan_file), 'control_rate_hz': float(control_rate_hz),
                           'task_count': int(task_count),
                           'initial_configuration': str(departure),
                           'results_file': str(out / 'results.json'), 'wait_for_recorder': record,
                           'lookahead': bool(lookahead), 'real_time_factor': rtf,
                           'faults': list(faults) if faults else ['']},
    }
    for name, values in table.items():
        values['counts_file'] = counts[name]
    return table


def write_params(path, name, values):
    """Write ``values`` as a ROS parameter file for node ``name`` (in any namespace).

    Keyed ``/**/<name>``, so in a process of several nodes (``nodes/loop.py``) only
    that node reads it; tuples become lists and numbers in lists floats, as the
    nodes' double-array parameters expect. Returns ``path``.
    """
    import yaml

    clean = {k: ([x if isinstance(x, str) else float(x) for x in v]
                 if isinstance(v, (list, tuple)) else v) for k, v in values.items()}
    Path(path).write_text(yaml.safe_dump({f'/**/{name}': {'ros__parameters': clean}}))
    return path


class ClaimError(Exception):
    """Another mission on this machine holds the names this one would use."""


def claim_dir():
    """Where the claims live: one folder per user in the temporary directory."""
    return Path(tempfile.gettempdir()) / f'auv_reconfig-claims-{os.getuid()}'


def claim(domain, namespace, clock):
    """Hold the run's names on this machine: (domain, namespace) and (domain, clock).

    Two missions started at the same moment both pass a discovery check (neither
    sees the other's nodes yet); a lock cannot be taken twice. The returned
    files keep the claims while they stay open (they are let go when the
    process ends, however it ends); ``ClaimError`` names the holder. DDS stays on
    loopback, so a mission elsewhere cannot share these names anyway.
    """
    folder = claim_dir()
    folder.mkdir(parents=True, exist_ok=True)
    held = []
    for what, key in (('namespace', f'/{namespace.strip("/")}'), ('clock', clock)):
        name = re.sub(r'[^A-Za-z0-9_.-]', '_', f'domain{domain}-{what}{key}')
        fh = open(folder / f'{name}.lock', 'a+')  # noqa: SIM115 - held for the run
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or 'another process'
            fh.close()
            for other in held:
                other.close()
            raise ClaimError(f'ROS domain {domain} {what} {key} is claimed by {holder} on this '
                             'machine: refusing to start a second mission on it (set '
                             'AUV_RECONFIG_DOMAIN_ID to a free domain, or use another '
                             '--namespace with --namespaced-clock)') from None
        fh.seek(0)
        fh.truncate()
        fh.write(f'process {os.getpid()}\n')
        fh.flush()
        held.append(fh)
    return held


def expected_bag_bytes(tasks):
    """A generous size of a run's bag, bytes: about 0.7 kB per control step was measured."""
    steps = sum(t.steps for t in tasks) + len(tasks) * int(15.0 / tasks[0].dt)
    return int(2048 * steps)


def departure_file(run_dir, vehicle, config):
    """Write ``config`` as the run's departure configuration YAML; its path.

    A vehicle leaves with the plan's first configuration set (servos turned,
    gains loaded) as an operator sets it before launch: the first task then
    starts after a settle, not a slew. The file is what ``auv-reconfig optimize``
    writes, so every node loads it as ``initial_configuration``.
    """
    import yaml

    from auv_reconfig.core.configuration import configuration_document

    path = Path(run_dir) / 'departure.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(configuration_document(config.renamed('departure'), vehicle)))
    return path
