"""The node suite of one vehicle, described once: the bring-up and the launch file read it.

Which executables run, in which order, which of them the mission cannot lose
(``essential``: its death ends the run) and which it can (restarted with
back-off, like ``launch_ros``' ``respawn``), how each says it is ready, and
every node's parameter overrides for a run. ``auv-reconfig mission``
(``app/mission.py``) and ``launch/mission.launch.py`` both build their node list
from ``SUITE`` and ``overrides``, so they cannot drift. Pure Python: importable
without rclpy or launch.
"""

import math
from dataclasses import dataclass
from pathlib import Path

from auv_reconfig.ros import names

PACKAGE = 'auv_reconfig'


@dataclass(frozen=True)
class NodeSpec:
    """One node of the suite: executable = node name = module under ``auv_reconfig.nodes``."""

    name: str
    essential: bool = True
    respawn: bool = False
    ready_marker: str = None  # a log line showing it is ready (the next waits for it)
    sim_time: bool = True


SUITE = (
    NodeSpec(names.RECORDER, essential=False, respawn=True, ready_marker='recording ',
             sim_time=False),
    NodeSpec(names.OPTIMIZER, essential=False, respawn=True, ready_marker='serving '),
    NodeSpec(names.SIMULATOR, sim_time=False),
    NodeSpec(names.CONTROLLER),
    NodeSpec(names.ALLOCATOR),
    NodeSpec(names.SUPERVISOR),
)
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
    for s in SUITE:
        if s.name == name:
            return s
    raise KeyError(name)


def overrides(mission_file, vehicle_file, control_rate_hz, real_time_factor, output_dir,
              record=True, task_count=0, base=None, current=(0.0, 0.0, 0.0), perturbation=None,
              faults=(), lookahead=True, plan_file=''):
    """{node name: {parameter: value}} of one run of the suite.

    ``mission_file`` and ``vehicle_file`` are absolute paths, ``output_dir`` the
    run's folder (the bag, results, loop statistics and message counts go
    there); ``base`` the configuration flown before the first answer (its gains
    go to the controller), ``current`` the first task's planned current,
    ``perturbation`` simulator parameters of the truth plant (``truth_*``,
    ``perturbation_seed``, ``sensor_noise`` ...), ``faults`` specs for the
    supervisor's ``faults`` parameter, ``plan_file`` the mission plan ('' the
    mission's own).
    """
    out = Path(output_dir)
    dt = 1.0 / float(control_rate_hz)
    rtf = math.inf if real_time_factor in (0.0, math.inf) else float(real_time_factor)
    counts = {n.name: str(out / 'counts' / f'{n.name}.json') for n in SUITE}
    table = {
        names.RECORDER: {'output': str(out / 'bag'), 'mission_file': mission_file,
                         'vehicle_file': vehicle_file},
        names.OPTIMIZER: {'vehicle_file': vehicle_file},
        names.SIMULATOR: {'vehicle_file': vehicle_file, 'mission_file': mission_file, 'dt': dt,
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
                           'results_file': str(out / 'results.json'), 'wait_for_recorder': record,
                           'lookahead': bool(lookahead),
                           'faults': list(faults) if faults else ['']},
    }
    for name, values in table.items():
        values['counts_file'] = counts[name]
    return table
