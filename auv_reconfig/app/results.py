"""``auv-reconfig results``: the evidence that per-task reconfiguration works.

Writes ``results/reconfiguration.md`` and ``results/convergence.png`` from a run
it performs now:

1. For each task of the default mission, the GA's configuration against the
   fixed RSM design: tracking RMS, energy, objective and the margins.
2. GA against uniform random search and CMA-ES at an equal evaluation budget
   (population × generations evaluations each), mean ± std of the best
   objective over several seeds, all from the same warm start and with the same
   objective and rollout.
"""

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from auv_reconfig.app.common import DEFAULT_MISSION, Parser, bounded, budget_type, run_command
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import OptimizerSettings, optimize
from auv_reconfig.core.search import cmaes_search, random_search


def _mean_std(values):
    values = np.asarray(values, dtype=float)
    return f"{values.mean():.3f} ± {values.std(ddof=1) if len(values) > 1 else 0.0:.3f}"


def results(argv):
    """Run the study and write the report; returns the exit status."""
    p = Parser(prog="auv-reconfig results", description=__doc__.splitlines()[0])
    p.add_argument("--mission", default=DEFAULT_MISSION)
    p.add_argument("--output-dir", default="results")
    p.add_argument("--seeds", type=bounded(int, 1, 100), default=5)
    p.add_argument("--population", type=budget_type("population"), default=64)
    p.add_argument("--generations", type=budget_type("generations"), default=40)
    args = p.parse_args(argv)
    mission = load_mission(args.mission)
    vehicle = mission.vehicle
    fixed = vehicle.baseline_configuration
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    budget = args.population * args.generations
    t_start = time.perf_counter()

    per_task = []
    study = {}
    for task in mission.tasks:
        ga, rnd, cma_, traces = [], [], [], {"GA": [], "random": [], "CMA-ES": []}
        best_run = None
        for seed in range(args.seeds):
            settings = OptimizerSettings(population=args.population,
                                         generations=args.generations, seed=seed)
            res = optimize(vehicle, task, fixed, settings)
            ga.append(res.best_fitness.objective)
            gens = np.repeat(res.history, args.population)[:budget]
            traces["GA"].append(gens)
            if best_run is None or res.best_fitness.objective < best_run.best_fitness.objective:
                best_run = res
            b, tr = random_search(vehicle, task, fixed, budget, args.population, seed=seed)
            rnd.append(b)
            traces["random"].append(tr)
            b, tr = cmaes_search(vehicle, task, fixed, budget, seed=seed)
            cma_.append(b)
            traces["CMA-ES"].append(tr)
            print(f"{task.name} seed {seed}: GA {ga[-1]:.3f}  random {rnd[-1]:.3f}  "
                  f"CMA-ES {cma_[-1]:.3f}", flush=True)
        per_task.append((task, best_run))
        study[task.name] = (ga, rnd, cma_, traces)

    lines = [
        "# Per-task reconfiguration against the fixed design",
        "",
        f"Mission `{mission.name}` ({Path(args.mission).name}), vehicle `{vehicle.name}`; "
        f"written by `auv-reconfig results` on "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} ({platform.machine()}, "
        f"{os.cpu_count()} cores), {time.perf_counter() - t_start:.0f} s.",
        "",
        "Objective J = rms / 0.1 m + 0.5 · mean power / 100 W + penalties (lower is better; "
        "see `core/optimizer.py`). Each task is flown from rest on its reference, with the "
        "task's current. The GA result is the best of "
        f"{args.seeds} seeds (population {args.population}, {args.generations} generations).",
        "",
        "## Optimised configuration vs the fixed RSM design",
        "",
        "| task | configuration | rms [m] | energy [J] | saturated | objective | "
        "rms margin | energy margin | objective margin |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    beats = []
    for task, res in per_task:
        fb, fc = res.best_fitness, res.current_fitness
        beats.append(fb.objective < fc.objective)
        lines.append(f"| {task.name} | {fixed.name} (fixed) | {fc.rms:.3f} | {fc.energy:.0f} | "
                     f"{fc.saturation:.1%} | {fc.objective:.3f} | | | |")
        lines.append(
            f"| {task.name} | GA | {fb.rms:.3f} | {fb.energy:.0f} | {fb.saturation:.1%} | "
            f"{fb.objective:.3f} | {fc.rms / max(fb.rms, 1e-12):.1f}x lower | "
            f"{(fb.energy - fc.energy) / fc.energy:+.0%} | "
            f"{(fc.objective - fb.objective) / fc.objective:.1%} lower |")
    lines += ["", "Chosen configurations (deg, gains, tracking point m):", ""]
    for task, res in per_task:
        b = res.best
        lines.append(f"- **{task.name}**: azimuth {np.round(np.degrees(b.azimuth), 1).tolist()}"
                     f", elevation {np.round(np.degrees(b.elevation), 1).tolist()}, "
                     f"kp {np.round(b.kp, 2).tolist()}, kd {np.round(b.kd, 2).tolist()}, "
                     f"r_p {np.round(b.tracking_point, 3).tolist()}")
    lines += [
        "",
        f"The optimised configuration beats the fixed one on "
        f"{sum(beats)} of {len(beats)} tasks.",
        "",
        f"## GA vs random search vs CMA-ES, {budget} evaluations each",
        "",
        f"Best objective found, mean ± std over {args.seeds} seeds (lower is better).",
        "",
        "| task | GA | random search | CMA-ES |",
        "|---|---|---|---|",
    ]
    for name, (ga, rnd, cma_, _) in study.items():
        lines.append(f"| {name} | {_mean_std(ga)} | {_mean_std(rnd)} | {_mean_std(cma_)} |")
    lines += ["", "![convergence](convergence.png)", ""]
    (out / "reconfiguration.md").write_text("\n".join(lines))
    _plot(study, budget, out / "convergence.png")
    print(f"wrote {out / 'reconfiguration.md'} and {out / 'convergence.png'}")
    return 0 if all(beats) else 1


def _plot(study, budget, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(study), figsize=(5 * len(study), 4), squeeze=False)
    evals = np.arange(1, budget + 1)
    for ax, (name, (_, _, _, traces)) in zip(axes[0], study.items(), strict=True):
        for label, runs in traces.items():
            runs = np.array([np.pad(r, (0, budget - len(r)), mode="edge")[:budget]
                             for r in runs])
            # Median line, band from the best to the worst seed (a ± std band is
            # meaningless on a log axis when the spread exceeds the mean).
            ax.plot(evals, np.median(runs, axis=0), label=label)
            ax.fill_between(evals, runs.min(axis=0), runs.max(axis=0), alpha=0.2)
        ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("evaluations")
        ax.set_ylabel("best objective J (median, min-max over seeds)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    """Entry point of ``auv-reconfig results``."""
    return run_command("auv-reconfig results", results, sys.argv[1:] if argv is None else argv)
