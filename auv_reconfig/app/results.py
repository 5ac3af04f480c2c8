"""``auv-reconfig results``: what per-task reconfiguration buys, measured honestly.

Writes ``results/reconfiguration.md``, ``results/reconfiguration.json`` and
``results/convergence.png`` from a run it performs now:

1. Designs per task, each scored on the nominal model and on a test set of
   plants no search saw (every corner of the vehicle's uncertainty block plus
   uniform random draws with sensor noise, from their own seed):
   the seed's fixed design (``rsm_fixed``, PD computed torque), the same
   angles with gains, integral gains and tracking point optimised (robust GA),
   the hand-picked ``vectored_hand``, the best single static configuration for
   the whole mission (robust GA on the sum of the task objectives, the same
   total budget), and per-task reconfiguration by the nominal GA (K = 1) and by
   the robust GA (K plants, scenario augmentation, validation on the corners).
   Every GA design is the best of ``--seeds`` restarts by the method's own
   selection score (its plants plus the corners: never the test set).
2. Mission energy per design, and the per-task gain over the best static
   design in objective and energy.
3. Search strategies at an equal number of evaluations on the robust objective
   (the same plants for all, per seed): the GA, CMA-ES at its default
   population with IPOP restarts, scipy's differential evolution at its
   defaults and random search; means, spreads over ``--compare-seeds`` seeds
   and two-sided Mann-Whitney p-values, and a plain statement of who wins.
"""

import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from auv_reconfig.app.common import DEFAULT_MISSION, Parser, bounded, budget_type, run_command
from auv_reconfig.core.designs import (
    config_summary,
    gains_only,
    optimize_static,
    score_design,
    selection_plants,
    test_set,
)
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import OptimizerSettings, Scorer, optimize
from auv_reconfig.core.search import cmaes_search, de_search, random_search

DESIGNS = (
    ("rsm_fixed", "fixed design (the seed's), PD"),
    ("fixed_angles_tuned", "fixed angles, gains tuned (robust GA)"),
    ("vectored_hand", "hand-picked vectored layout"),
    ("static_mission", "best static configuration for the mission (robust GA)"),
    ("reconfigured_nominal", "per-task reconfiguration, nominal GA (K = 1)"),
    ("reconfigured_robust", "per-task reconfiguration, robust GA"),
)
SEARCHES = ("GA", "CMA-ES", "DE", "random")


def _best_of(runs, score):
    """The run whose configuration scores lowest."""
    values = [score(r.best) for r in runs]
    return runs[int(np.argmin(values))], values


def _robust_score(vehicle, task, settings, selector):
    s = Scorer(vehicle, task, settings, ensemble=selector)
    return lambda config: s.ensemble_fitness(config.to_vector()[None])[0].objective


def _nominal_score(vehicle, task, settings):
    s = Scorer(vehicle, task, dataclasses.replace(settings, ensemble=1))
    return lambda config: s.fitness(config.to_vector()[None])[0].objective


def _compare(vehicle, task, start, settings, seeds, log):
    """Best robust objective per search and seed at equal evaluations; traces."""
    budget = settings.population * settings.generations
    plain = dataclasses.replace(settings, validate="none", adversarial=0)
    values = {k: [] for k in SEARCHES}
    traces = {k: [] for k in SEARCHES}
    for seed in range(seeds):
        s = dataclasses.replace(plain, seed=seed)
        ga = optimize(vehicle, task, start, s)
        values["GA"].append(min(ga.history))
        traces["GA"].append(np.repeat(ga.history, settings.population)[:budget])
        for name, fn in (("CMA-ES", cmaes_search), ("DE", de_search)):
            best, trace = fn(vehicle, task, start, budget, seed=seed, settings=s)
            values[name].append(best)
            traces[name].append(trace)
        best, trace = random_search(vehicle, task, start, budget, settings.population,
                                    seed=seed, settings=s)
        values["random"].append(best)
        traces["random"].append(trace)
        log(f"{task.name} seed {seed}: " + "  ".join(f"{k} {values[k][-1]:.3f}"
                                                     for k in SEARCHES))
    return values, traces


def _verdict(values):
    """Mann-Whitney p-values of the GA against each other search and who wins."""
    out = {}
    ga = np.asarray(values["GA"])
    for name in SEARCHES[1:]:
        other = np.asarray(values[name])
        p = float(mannwhitneyu(ga, other, alternative="two-sided").pvalue) \
            if len(ga) > 1 else float("nan")
        if p < 0.05:
            winner = "GA" if np.median(ga) < np.median(other) else name
        else:
            winner = "tie (no significant difference)"
        out[name] = {"p": p, "winner": winner}
    return out


def study(args, log=print, mission=None):
    """Run everything (on ``mission``, else ``args.mission``); return the JSON-ready results."""
    mission = mission or load_mission(args.mission)
    vehicle = mission.vehicle
    for name in args.tasks or ():
        mission.task(name)  # an unknown name: one line, before any search
    tasks = [t for t in mission.tasks if not args.tasks or t.name in args.tasks]
    robust = OptimizerSettings(population=args.population, generations=args.generations,
                               ensemble=args.ensemble)
    nominal = dataclasses.replace(robust, ensemble=1)
    fixed = vehicle.baseline_configuration
    selector = selection_plants(vehicle, robust)
    tests = test_set(vehicle, args.draws)
    designs = {t.name: {} for t in tasks}
    runs = {t.name: {} for t in tasks}
    for task in tasks:
        d = designs[task.name]
        d["rsm_fixed"] = fixed
        if "vectored_hand" in vehicle.configurations:
            d["vectored_hand"] = vehicle.configuration("vectored_hand")
        score_r = _robust_score(vehicle, task, robust, selector)
        seeds = range(args.seeds)
        tuned, _ = _best_of([gains_only(vehicle, task, fixed, dataclasses.replace(robust,
                                                                                  seed=s))
                             for s in seeds], score_r)
        d["fixed_angles_tuned"] = tuned.best.renamed(f"{task.name}_fixed_angles_tuned")
        nom, _ = _best_of([optimize(vehicle, task, fixed, dataclasses.replace(nominal, seed=s))
                           for s in seeds], _nominal_score(vehicle, task, nominal))
        d["reconfigured_nominal"] = nom.best.renamed(f"{task.name}_nominal")
        rob, _ = _best_of([optimize(vehicle, task, fixed, dataclasses.replace(robust, seed=s))
                           for s in seeds], score_r)
        d["reconfigured_robust"] = rob.best.renamed(f"{task.name}_robust")
        runs[task.name] = {"nominal": nom, "robust": rob, "tuned": tuned}
        log(f"{task.name}: designs found")
    statics = [optimize_static(vehicle, tasks, fixed, dataclasses.replace(robust, seed=s))
               for s in range(args.seeds)]

    def static_score(config):
        return sum(_robust_score(vehicle, t, robust, selector)(config) for t in tasks)

    static, _ = _best_of(statics, static_score)
    for task in tasks:
        designs[task.name]["static_mission"] = static.best
    log("static design found")

    table = {}
    for task in tasks:
        table[task.name] = {}
        for key, _ in DESIGNS:
            if key in designs[task.name]:
                row = score_design(vehicle, task, designs[task.name][key], robust, tests)
                row["configuration"] = config_summary(designs[task.name][key])
                table[task.name][key] = row
    energy = {}
    for key, _ in DESIGNS:
        rows = [table[t.name][key] for t in tasks if key in table[t.name]]
        if len(rows) == len(tasks):
            energy[key] = {"nominal": sum(r["nominal_energy"] for r in rows),
                           "test_mean": sum(r["test_mean_energy"] for r in rows)}
    comparison = {}
    for task in tasks:
        values, traces = _compare(vehicle, task, fixed, robust, args.compare_seeds, log)
        comparison[task.name] = {"values": values, "verdict": _verdict(values),
                                 "traces": traces}
    return {"mission": mission.name, "vehicle": vehicle.name, "tasks": [t.name for t in tasks],
            "settings": {"population": args.population, "generations": args.generations,
                         "ensemble": args.ensemble, "seeds": args.seeds,
                         "compare_seeds": args.compare_seeds,
                         "test_plants": tests.size,
                         "uncertainty": dataclasses.asdict(vehicle.uncertainty)},
            "designs": table, "mission_energy": energy, "comparison": comparison,
            "meta": {"written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                     "machine": f"{platform.machine()}, {os.cpu_count()} cores"}}


def _mean_std(values):
    v = np.asarray(values, dtype=float)
    return f"{v.mean():.3f} ± {v.std(ddof=1) if v.size > 1 else 0.0:.3f}"


def _pct(new, old):
    return (new - old) / old if old else float("nan")


def markdown(res, wall):
    """The study's text."""
    s = res["settings"]
    tasks = res["tasks"]
    lines = [
        "# What per-task reconfiguration buys, measured on plants unlike the model",
        "",
        f"Mission `{res['mission']}`, vehicle `{res['vehicle']}`; written by `auv-reconfig "
        f"results` on {res['meta']['written']} ({res['meta']['machine']}), {wall:.0f} s. "
        f"GA: population {s['population']}, {s['generations']} generations; robust scoring "
        f"on K = {s['ensemble']} plants (Latin hypercube over the uncertainty block, worst "
        "corners added at 2/3 of the run, the answer checked on every corner); every GA "
        f"design is the best of {s['seeds']} restarts.",
        "",
        "Test set: every corner of the vehicle's uncertainty block plus random draws with "
        f"sensor noise, {s['test_plants']} plants no search saw. Uncertainty block: "
        + ", ".join(f"{k} ±{v}" for k, v in s["uncertainty"].items()
                    if k in ("added_mass", "linear_damping", "quadratic_damping", "mass",
                             "thrust_coefficient"))
        + f", current-estimate error ±{s['uncertainty']['current_error']} m/s.",
        "Lost control: diverged, RMS > 0.1 m, > 50 % of steps saturated, or |roll|, "
        "|pitch| > 30°. RMS at the tracking point; bow: the nose's error.",
        "",
    ]
    for task in tasks:
        lines += [f"## {task}", "",
                  "| design | nominal rms cm | nominal energy J | objective | test mean rms cm "
                  "| test worst rms cm | test worst bow cm | lost (of plants) |",
                  "|---|---|---|---|---|---|---|---|"]
        for key, label in DESIGNS:
            r = res["designs"][task].get(key)
            if r is None:
                continue
            lines.append(f"| {label} | {100 * r['nominal_rms']:.2f} | {r['nominal_energy']:.0f} | "
                         f"{r['objective']:.3f} | {100 * r['test_mean_rms']:.2f} | "
                         f"{100 * r['test_worst_rms']:.2f} | {100 * r['test_worst_rms_bow']:.2f}"
                         f" | {r['lost']} of {r['test_plants']} |")
        lines.append("")
    e = res["mission_energy"]
    lines += ["## Mission energy", "", "| design | nominal J | mean over the test set J |",
              "|---|---|---|"]
    for key, label in DESIGNS:
        if key in e:
            lines.append(f"| {label} | {e[key]['nominal']:.0f} | {e[key]['test_mean']:.0f} |")
    lines.append("")
    if "static_mission" in e and "reconfigured_robust" in e:
        st, rc = e["static_mission"], e["reconfigured_robust"]
        objs = [(res["designs"][t]["static_mission"]["objective"],
                 res["designs"][t]["reconfigured_robust"]["objective"]) for t in tasks]
        o_static, o_rec = sum(a for a, _ in objs), sum(b for _, b in objs)
        worst = max(res["designs"][t]["reconfigured_robust"]["test_worst_rms"] for t in tasks)
        lost = sum(res["designs"][t]["reconfigured_robust"]["lost"] for t in tasks)
        lines += [
            "**Per-task reconfiguration against the best static design** (both robust GA, "
            "same budget): summed nominal objective "
            f"{o_static:.3f} → {o_rec:.3f} ({_pct(o_rec, o_static):+.0%}), mission energy "
            f"{st['nominal']:.0f} J → {rc['nominal']:.0f} J "
            f"({_pct(rc['nominal'], st['nominal']):+.0%}) "
            f"nominal and {st['test_mean']:.0f} J → {rc['test_mean']:.0f} J "
            f"({_pct(rc['test_mean'], st['test_mean']):+.0%}) over the test set. The robust "
            f"per-task configurations' worst test RMS is {100 * worst:.2f} cm, control lost "
            f"on {lost} test plants.", ""]
    lines += ["## Search strategies at an equal number of evaluations", "",
              f"Best robust objective after {s['population'] * s['generations']} evaluations, "
              f"mean ± std over {s['compare_seeds']} seeds (lower is better); p: two-sided "
              "Mann-Whitney U of the GA against each.", "",
              "| task | GA | CMA-ES (default λ, IPOP) | DE (scipy defaults) | random | verdict |",
              "|---|---|---|---|---|---|"]
    wins = {}
    for task in tasks:
        c = res["comparison"][task]
        cells = [_mean_std(c["values"][k]) for k in SEARCHES]
        verdict = "; ".join(f"vs {k}: {v['winner']} (p = {v['p']:.2g})"
                            for k, v in c["verdict"].items())
        for k, v in c["verdict"].items():
            wins.setdefault(k, []).append(v["winner"])
        lines.append(f"| {task} | " + " | ".join(cells) + f" | {verdict} |")
    lines.append("")
    plain = []
    for k, w in wins.items():
        ga = sum(x == "GA" for x in w)
        other = sum(x == k for x in w)
        ties = len(w) - ga - other
        plain.append(f"against {k} the GA wins {ga}, loses {other} and ties {ties} of "
                     f"{len(w)} tasks")
    lines += ["In plain words: " + "; ".join(plain) + ".", "",
              "![convergence](convergence.png)", ""]
    return "\n".join(lines)


def _plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = res["tasks"]
    budget = res["settings"]["population"] * res["settings"]["generations"]
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 4), squeeze=False)
    evals = np.arange(1, budget + 1)
    for ax, task in zip(axes[0], tasks, strict=True):
        for label, runs in res["comparison"][task]["traces"].items():
            runs = np.array([np.pad(np.asarray(r), (0, max(0, budget - len(r))), mode="edge")
                             [:budget] for r in runs])
            ax.plot(evals, np.median(runs, axis=0), label=label)
            ax.fill_between(evals, runs.min(axis=0), runs.max(axis=0), alpha=0.2)
        ax.set_yscale("log")
        ax.set_title(task)
        ax.set_xlabel("evaluations")
        ax.set_ylabel("best robust objective (median, min-max over seeds)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def results(argv):
    """Run the study and write the report; returns the exit status."""
    p = Parser(prog="auv-reconfig results", description=__doc__.splitlines()[0])
    p.add_argument("--mission", default=DEFAULT_MISSION)
    p.add_argument("--output-dir", default="results")
    p.add_argument("--seeds", type=bounded(int, 1, 20), default=3,
                   help="GA restarts per design (the best by its own selection score)")
    p.add_argument("--compare-seeds", type=bounded(int, 1, 100), default=5,
                   help="seeds of the search-strategy comparison")
    p.add_argument("--population", type=budget_type("population"), default=64)
    p.add_argument("--generations", type=budget_type("generations"), default=40)
    p.add_argument("--ensemble", type=budget_type("ensemble"), default=8)
    p.add_argument("--draws", type=bounded(int, 0, 1000), default=32,
                   help="random plants in the test set besides the corners")
    p.add_argument("--tasks", nargs="*", default=None, help="only these tasks")
    args = p.parse_args(argv)
    mission = load_mission(args.mission)
    for name in args.tasks or ():
        mission.task(name)  # before the output directory is made
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = study(args, log=lambda line: print(line, flush=True), mission=mission)
    wall = time.perf_counter() - t0
    (out / "reconfiguration.md").write_text(markdown(res, wall))
    _plot(res, out / "convergence.png")
    slim = dict(res)
    slim["comparison"] = {t: {k: v for k, v in c.items() if k != "traces"}
                          for t, c in res["comparison"].items()}
    slim["wall_time_s"] = wall
    (out / "reconfiguration.json").write_text(json.dumps(slim, indent=2))
    print(f"wrote {out / 'reconfiguration.md'}, {out / 'reconfiguration.json'} and "
          f"{out / 'convergence.png'} ({wall:.0f} s)")
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig results``."""
    return run_command("auv-reconfig results", results, sys.argv[1:] if argv is None else argv)
