"""``auv-reconfig simulate``: a whole mission flown in-process, fixed or reconfigured.

How the reconfiguration is shown to beat the fixed design without ROS: every
task is flown from rest on its reference; with ``--reconfigure`` (the default)
the GA chooses a configuration per task starting from the one flown before; with
``--plan`` the mission plan's per-task configurations fly beside the vehicle's
named ones. With ``--perturb`` every configuration is also flown on a truth plant
that differs from the model the controller and the GA use (``seed=N`` draws one
from the vehicle file's uncertainty block; or factors such as
``added_mass=1.2,damping=0.8,current_error=0.1:0:0``), so the table shows what a
configuration tuned on the model does on a vehicle that is not the model.
"""

import dataclasses
import sys
import time

from auv_reconfig.app.common import (
    DEFAULT_MISSION,
    Parser,
    Progress,
    add_budget,
    bounded,
    deg,
    run_command,
    settings_from_args,
    table,
)
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import evaluate, optimize
from auv_reconfig.core.uncertainty import Ensemble, parse_perturbation


def simulate_mission(mission, reconfigure=True, settings=None, progress=True, names=None,
                     truth=None, plan=None):
    """Fly every task in-process; rows of (task, name, config, nominal Fitness, truth Fitness).

    ``truth`` (a Perturbation) is the plant the configurations are also flown on
    (None: only the nominal model; the last item is then None); ``plan`` (a
    core.plan.Plan) adds each task's planned configuration.
    """
    vehicle = mission.vehicle
    names = names if names is not None else list(vehicle.configurations)
    truth_set = None if truth is None else Ensemble.of([truth], vehicle.uncertainty.sensor_noise)
    rows = []
    current = vehicle.baseline_configuration
    for task in mission.tasks:
        configs = [vehicle.configuration(n) for n in names]
        if plan is not None:
            configs.append(plan.configuration(task.name).renamed('the plan'))
        if reconfigure:
            s = settings or dataclasses.replace(mission.budget, deadline=0.0)
            bar = Progress(s.generations, task.name, enabled=progress)
            try:
                result = optimize(vehicle, task, current, s, progress=bar)
            finally:
                bar.close()
            current = result.best.renamed('reconfigured (GA)')
            configs.append(current)
        nominal = evaluate(vehicle, task, configs)
        real = evaluate(vehicle, task, configs, ensemble=truth_set) if truth_set else \
            [None] * len(configs)
        for config, fit, tfit in zip(configs, nominal, real, strict=True):
            rows.append((task, config.name, config, fit, tfit))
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
    mode.add_argument("--plan", action="store_true",
                      help="the vehicle's named configurations and the mission plan's "
                      "(auv-reconfig plan), no optimisation")
    p.add_argument("--perturb", metavar="SPEC",
                   help="also fly a truth plant unlike the model: seed=N or factors, e.g. "
                   "added_mass=1.2,damping=0.8,thrust=0.95,current_error=0.1:0:0[,noise]")
    p.add_argument("--ensemble", type=bounded(int, 1, 64), default=None,
                   help="truth plants per candidate in the GA's robust score (default: the "
                   "mission's optimizer block, else 1 = nominal model only)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_budget(p)
    args = p.parse_args(argv)
    mission = load_mission(args.mission, vehicle_path=args.vehicle)
    truth = parse_perturbation(args.perturb, mission.vehicle) if args.perturb else None
    extra = {} if args.ensemble is None else {"ensemble": args.ensemble}
    t0 = time.perf_counter()
    plan = None
    if args.plan:
        from auv_reconfig.core.plan import default_plan_path, load_plan

        plan = load_plan(default_plan_path(mission), mission)
    search = not (args.fixed or args.plan)
    rows = simulate_mission(mission, reconfigure=search,
                            settings=settings_from_args(args, mission, **extra) if search
                            else None, progress=not args.quiet, truth=truth, plan=plan)
    out = []
    for task, name, config, fit, tfit in rows:
        line = [task.name, name, deg(config.azimuth), deg(config.elevation),
                f"{fit.rms:.3f}", f"{fit.energy:.0f}", f"{fit.saturation:.1%}",
                "yes" if fit.diverged else "no"]
        if tfit is not None:
            line += [f"{tfit.rms:.3f}", f"{tfit.energy:.0f}", "yes" if tfit.lost else "no"]
        out.append(line)
    print(f"mission {mission.name}, vehicle {mission.vehicle.name}, {len(mission.tasks)} tasks "
          f"({time.perf_counter() - t0:.1f} s)" + ("" if truth is None else
                                                    f"; truth: {truth.describe()}"))
    head = ["task", "configuration", "azimuth [deg]", "elevation [deg]", "rms [m]",
            "energy [J]", "saturated", "diverged"]
    if truth is not None:
        head += ["truth rms [m]", "truth energy [J]", "lost control"]
    print(table(head, out))
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig simulate``."""
    return run_command("auv-reconfig simulate", _simulate,
                       sys.argv[1:] if argv is None else argv)
