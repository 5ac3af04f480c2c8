"""``auv-reconfig optimize``: the best configuration for one task of a mission, as YAML.

What a designer uses for the seed paper's preliminary design step: the GA runs
in-process (no ROS), prints the fixed-vs-optimised table and the Pareto front,
and writes a configuration file the nodes load (``initial_configuration``).
"""

import sys
from pathlib import Path

import numpy as np
import yaml

from auv_reconfig.app.common import (
    DEFAULT_MISSION,
    Parser,
    Progress,
    UsageError,
    add_budget,
    deg,
    run_command,
    settings_from_args,
    table,
)
from auv_reconfig.core.configuration import configuration_document
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import optimize


def _optimize(argv):
    p = Parser(prog="auv-reconfig optimize",
               description="Find the best propulsive configuration for one task.")
    p.add_argument("--mission", default=DEFAULT_MISSION, help="mission YAML")
    p.add_argument("--vehicle", help="vehicle YAML (default: the mission's)")
    p.add_argument("--task", required=True, help="task name in the mission")
    p.add_argument("--start", default=None,
                   help="named configuration of the vehicle to start from (default baseline)")
    p.add_argument("--output", help="configuration YAML to write "
                   "(default configurations/<vehicle>_<task>.yaml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_budget(p)
    args = p.parse_args(argv)
    mission = load_mission(args.mission, vehicle_path=args.vehicle)
    vehicle = mission.vehicle
    task = mission.task(args.task)
    start = vehicle.configuration(args.start) if args.start else vehicle.baseline_configuration
    settings = settings_from_args(args, mission)
    # Where the answer goes is checked before the search, not after it.
    out = Path(args.output or f"configurations/{vehicle.name}_{task.name}.yaml")
    if out.is_dir():
        raise UsageError(f"--output: {out} is a directory; give a file name")
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = Progress(settings.generations, task.name, enabled=not args.quiet)
    try:
        result = optimize(vehicle, task, start, settings, progress=bar)
    finally:
        bar.close()
    best, fb, fc = result.best, result.best_fitness, result.current_fitness
    rows = [[start.name, f"{fc.rms:.3f}", f"{fc.energy:.0f}", f"{fc.saturation:.1%}",
             f"{fc.objective:.3f}"],
            [best.name, f"{fb.rms:.3f}", f"{fb.energy:.0f}", f"{fb.saturation:.1%}",
             f"{fb.objective:.3f}"]]
    print(f"task {task.name} ({task.kind}, {task.total_duration():.0f} s at "
          f"{1 / task.dt:g} Hz) on {vehicle.name}: {result.generations_done} generations, "
          f"{result.evaluations} evaluations, {result.wall_time:.2f} s "
          f"(stopped by {result.stopped_by})")
    print(table(["configuration", "rms [m]", "energy [J]", "saturated", "objective"], rows))
    print(f"azimuth   [deg] {deg(best.azimuth)}")
    print(f"elevation [deg] {deg(best.elevation)}")
    print(f"kp {np.round(best.kp, 3).tolist()}  kd {np.round(best.kd, 3).tolist()}  "
          f"tracking point [m] {np.round(best.tracking_point, 3).tolist()}")
    print(f"Pareto front: {len(result.pareto_rms_energy)} points (rms m, energy J) "
          + ", ".join(f"({r:.3f}, {e:.0f})" for r, e in result.pareto_rms_energy[:6])
          + (" ..." if len(result.pareto_rms_energy) > 6 else ""))
    doc = configuration_document(best, vehicle, task=task.name,
                                 fitness={"rms": fb.rms, "energy": fb.energy,
                                          "saturation": fb.saturation,
                                          "objective": fb.objective})
    doc["created_by"] = (f"auv-reconfig optimize --task {task.name} --population "
                         f"{settings.population} --generations {settings.generations} "
                         f"--seed {settings.seed}")
    out.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    print(f"wrote {out}")
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig optimize``."""
    return run_command("auv-reconfig optimize", _optimize,
                       sys.argv[1:] if argv is None else argv)
