"""``auv-reconfig simulate``: a whole mission flown in-process, fixed or reconfigured.

How the reconfiguration is shown to beat the fixed design without ROS: every
task is flown from rest on its reference; with ``--reconfigure`` the GA chooses
a configuration per task starting from the one flown before, as the supervisor
does.
"""

import dataclasses
import sys
import time

from auv_reconfig.app.common import (
    DEFAULT_MISSION,
    Parser,
    Progress,
    add_budget,
    deg,
    run_command,
    settings_from_args,
    table,
)
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import evaluate, optimize


def simulate_mission(mission, reconfigure=True, settings=None, progress=True, names=None):
    """Fly every task in-process; rows of (task, configuration name, config, Fitness)."""
    vehicle = mission.vehicle
    names = names if names is not None else list(vehicle.configurations)
    rows = []
    current = vehicle.baseline_configuration
    for task in mission.tasks:
        configs = [vehicle.configuration(n) for n in names]
        for config, fit in zip(configs, evaluate(vehicle, task, configs), strict=True):
            rows.append((task, config.name, config, fit))
        if reconfigure:
            s = settings or dataclasses.replace(mission.budget, deadline=0.0)
            bar = Progress(s.generations, task.name, enabled=progress)
            try:
                result = optimize(vehicle, task, current, s, progress=bar)
            finally:
                bar.close()
            current = result.best
            rows.append((task, "reconfigured (GA)", result.best, result.best_fitness))
    return rows


def _simulate(argv):
    p = Parser(prog="auv-reconfig simulate",
               description="Fly a whole mission in-process and print per-task metrics.")
    p.add_argument("--mission", default=DEFAULT_MISSION, help="mission YAML")
    p.add_argument("--vehicle", help="vehicle YAML (default: the mission's)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--reconfigure", action="store_true",
                      help="optimise a configuration per task (default)")
    mode.add_argument("--fixed", action="store_true",
                      help="only the vehicle's named configurations, no optimisation")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_budget(p)
    args = p.parse_args(argv)
    mission = load_mission(args.mission, vehicle_path=args.vehicle)
    t0 = time.perf_counter()
    rows = simulate_mission(mission, reconfigure=not args.fixed,
                            settings=None if args.fixed else settings_from_args(args, mission),
                            progress=not args.quiet)
    out = []
    for task, name, config, fit in rows:
        out.append([task.name, name, deg(config.azimuth), deg(config.elevation),
                    f"{fit.rms:.3f}", f"{fit.energy:.0f}", f"{fit.saturation:.1%}",
                    "yes" if fit.diverged else "no"])
    print(f"mission {mission.name}, vehicle {mission.vehicle.name}, {len(mission.tasks)} tasks "
          f"({time.perf_counter() - t0:.1f} s)")
    print(table(["task", "configuration", "azimuth [deg]", "elevation [deg]", "rms [m]",
                 "energy [J]", "saturated", "diverged"], out))
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig simulate``."""
    return run_command("auv-reconfig simulate", _simulate,
                       sys.argv[1:] if argv is None else argv)
