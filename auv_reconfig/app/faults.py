"""``auv-reconfig faults``: a thruster dies mid-survey; what each answer gives back.

Writes ``results/fault_recovery.md`` and ``results/fault_recovery.json``: for each
RSM thruster failing in the middle of the survey, and for one BlueROV2 Heavy
thruster, the tracking RMS over the rest of the task with no reaction, with
re-allocation only, with the mission plan's contingency applied by the mission
policy at the next control step, and with the policy's live refinement of the
rest of the task from the contingency (``core.recovery``), with the time from
the fault to its detection and to the new configuration. The survey is flown
with its plan's configuration (``auv-reconfig plan``; the Heavy: its stock
frame, fixed thrusters, so its plan tunes gains and tracking point).
"""

import json
import math
import sys
import time
from pathlib import Path

from auv_reconfig.app.common import (
    DEFAULT_MISSION,
    REPO,
    Parser,
    bounded,
    budget_type,
    run_command,
)
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.plan import default_plan_path, load_plan
from auv_reconfig.core.recovery import STRATEGIES, healthy_reference, recovery_table
from auv_reconfig.core.settings import OptimizerSettings

HEAVY = REPO / "config" / "missions" / "tidal_turbine_heavy.yaml"
LABELS = {"none": "no reaction", "reallocate": "re-allocation",
          "contingency": "the plan's contingency", "refined": "contingency + live refinement"}


def _section(name, vehicle, task, plan, settings, thrusters, rtf, log):
    config = plan.configuration(task.name)
    log(f"{name}: flying {task.name} with {config.name}")
    base = healthy_reference(vehicle, task, config)
    rows = recovery_table(vehicle, task, plan, thrusters, settings=settings,
                          real_time_factor=rtf)
    for r in rows:
        log(f"  {r['thruster']:<16} {r['strategy']:<11} rest rms {100 * r['rms_rest']:.2f} cm")
    return {"vehicle": vehicle.name, "task": task.name, "configuration": config.name,
            "healthy_rms_rest": base, "rows": rows}


def _fmt(v, spec, scale=1.0):
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else \
        format(v * scale, spec)


def markdown(res, wall):
    """The study's text."""
    s = res["settings"]
    lines = ["# A thruster dies in the middle of the survey", "",
             f"Written by `auv-reconfig faults` on {res['written']}, {wall:.0f} s. The fault "
             "(a dead thruster) comes at half the task; the rest of the task is scored. "
             "Detection works from the thruster feedback only (commanded vs measured "
             "thrust). The plan's contingency (a robust GA search for the task with that "
             "thruster dead, made before departure) applies at the next control step; the "
             "live refinement from it: robust GA, population "
             f"{s['population']}, {s['generations']} generations, K = {s['ensemble']} "
             f"plants, its answer applied after its wall time at a real-time factor of "
             f"{s['real_time_factor']:g} when it beats the contingency on the same plants.",
             ""]
    for sec in res["sections"]:
        lines += [f"## {sec['vehicle']}, {sec['task']} ({sec['configuration']})", "",
                  f"Healthy, the same stretch: {100 * sec['healthy_rms_rest']:.2f} cm RMS.", "",
                  "| thruster | answer | rest RMS cm | detected after s | new configuration "
                  "after s | search wall s | generations |", "|---|---|---|---|---|---|---|"]
        for r in sec["rows"]:
            lines.append(
                f"| {r['thruster']} | {LABELS[r['strategy']]} | {_fmt(r['rms_rest'], '.2f', 100)} "
                f"| {_fmt(r['detected_after_s'], '.2f')} | {_fmt(r['applied_after_s'], '.2f')} "
                f"| {_fmt(r['search_wall_s'], '.1f')} | {r['generations'] or '—'} |")
        lines.append("")
        by = {(r["thruster"], r["strategy"]): r for r in sec["rows"]}
        parts = [f"{t}: " + " → ".join(f"{100 * by[(t, k)]['rms_rest']:.1f}" for k in STRATEGIES)
                 + " cm" for t in dict.fromkeys(r["thruster"] for r in sec["rows"])]
        lines += ["No reaction → re-allocation → contingency → contingency + refinement: "
                  + "; ".join(parts) + ".", ""]
    return "\n".join(lines)


def faults(argv):
    """Run the study and write the files; returns the exit status."""
    p = Parser(prog="auv-reconfig faults", description=__doc__.splitlines()[0])
    p.add_argument("--mission", default=DEFAULT_MISSION)
    p.add_argument("--heavy-mission", default=str(HEAVY),
                   help="the BlueROV2 Heavy's mission (its plan beside it)")
    p.add_argument("--output-dir", default="results")
    p.add_argument("--population", type=budget_type("population"), default=64)
    p.add_argument("--generations", type=budget_type("generations"), default=40)
    p.add_argument("--ensemble", type=budget_type("ensemble"), default=8)
    p.add_argument("--real-time-factor", type=bounded(float, 1e-3, 1e6), default=5.0)
    p.add_argument("--heavy-thruster", default="t1", help="the BlueROV2 Heavy thruster to fail")
    p.add_argument("--thrusters", nargs="*", default=None,
                   help="RSM thrusters to fail (default: each)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    settings = OptimizerSettings(population=args.population, generations=args.generations,
                                 ensemble=args.ensemble, seed=7)
    # Every input is checked before the first search (minutes of work).
    mission = load_mission(args.mission)
    v, task = mission.vehicle, mission.task("survey")
    plan = load_plan(default_plan_path(mission), mission)
    heavy = load_mission(args.heavy_mission)
    hv = heavy.vehicle
    heavy_plan = load_plan(default_plan_path(heavy), heavy)
    names = args.thrusters or list(v.thrusters.names)
    for option, name, known in [*(("--thrusters", n, v.thrusters.names) for n in names),
                                ("--heavy-thruster", args.heavy_thruster, hv.thrusters.names)]:
        if name not in known:
            raise ValueError(f"{option}: no thruster {name!r} (thrusters: {', '.join(known)})")
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections = []
    sections.append(_section("RSM", v, task, plan, settings, names, args.real_time_factor,
                             print))
    sections.append(_section("Heavy", hv, heavy.task("survey"), heavy_plan, settings,
                             [args.heavy_thruster], args.real_time_factor, print))
    wall = time.perf_counter() - t0
    res = {"written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "settings": {"population": args.population, "generations": args.generations,
                        "ensemble": args.ensemble, "real_time_factor": args.real_time_factor},
           "strategies": list(STRATEGIES), "sections": sections, "wall_time_s": wall}
    (out / "fault_recovery.md").write_text(markdown(res, wall))
    (out / "fault_recovery.json").write_text(json.dumps(res, indent=2, default=float))
    print(f"wrote {out / 'fault_recovery.md'} and {out / 'fault_recovery.json'} ({wall:.0f} s)")
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig faults``."""
    return run_command("auv-reconfig faults", faults, sys.argv[1:] if argv is None else argv)
