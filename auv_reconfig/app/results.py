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
   total budget), the static design's angles with gains re-tuned per task
   (*held*: the robust GA per task at the per-task budget), one angle set for
   the mission with per-task gains optimised together (*joint*:
   ``designs.optimize_joint`` at the static design's budget, started from the
   held design), and per-task reconfiguration by the nominal GA (K = 1), by the
   robust GA (K plants, scenario augmentation, validation on the corners) and by
   the robust GA on the stress block (the design block widened).
   Every GA design is the best of ``--seeds`` restarts by the method's own
   selection score (its plants plus the corners: never the test set).
2. Every design also on a stress set beyond the design block (the vehicle's
   ``stress:``: wider parameter errors, a longer or shorter thrust lag, slower
   servos, twice the sensor noise; each task flown from the previous task's
   angles, the servos slewing) and on one axis at a time pushed out in steps:
   which axis breaks a design first.
3. Mission energy per design; the per-task gain over the best static design in
   objective and energy, and how much of it the fixed-angle designs with
   per-task gains recover (gain scheduling) and how much only reorientation
   gives, per seed and with its spread.
4. Search strategies at an equal number of evaluations on the robust objective
   (the same plants for all, per seed): the GA, CMA-ES at its default
   population with IPOP restarts, scipy's differential evolution at its
   defaults and random search; means, spreads over ``--compare-seeds`` seeds
   and two-sided Mann-Whitney p-values, and a plain statement of who wins.
"""

import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu, wilcoxon

from auv_reconfig.app.common import DEFAULT_MISSION, Parser, bounded, budget_type, run_command
from auv_reconfig.core.designs import (
    SWEEP_AXES,
    config_summary,
    gains_only,
    optimize_joint,
    optimize_static,
    plant_objectives,
    score_design,
    score_sweep,
    selection_plants,
    stress_set,
    sweep,
    test_set,
)
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.optimizer import optimize
from auv_reconfig.core.scoring import Scorer
from auv_reconfig.core.search import cmaes_search, de_search, random_search
from auv_reconfig.core.settings import OptimizerSettings

DESIGNS = (
    ("rsm_fixed", "fixed design (the seed's), PD"),
    ("fixed_angles_tuned", "fixed angles, gains tuned (robust GA)"),
    ("vectored_hand", "hand-picked vectored layout"),
    ("static_mission", "best static configuration for the mission (robust GA)"),
    ("static_held", "static angles, per-task gains (held)"),
    ("static_joint", "static angles, per-task gains (joint)"),
    ("reconfigured_nominal", "per-task reconfiguration, nominal GA (K = 1)"),
    ("reconfigured_robust", "per-task reconfiguration, robust GA"),
    ("reconfigured_wide", "per-task reconfiguration, robust GA on the stress block"),
)
SEARCHES = ("GA", "CMA-ES", "DE", "random")
# The designs whose per-seed objectives give the shares' spread (static → fixed angles with
# per-task gains → per-task reconfiguration).
SHARE_DESIGNS = ("static_mission", "static_held", "static_joint", "reconfigured_robust")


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


def _share(static, fixed, reconfigured):
    """Share of the gap static → reconfigured that ``fixed`` leaves to reorientation."""
    gap = static - reconfigured
    return (fixed - reconfigured) / gap if gap > 0 else float("nan")


def _shares(per_seed, best):
    """Gain scheduling vs reorientation: the shares over the seeds, their spread and the best's.

    ``per_seed[design]`` is a list (over seeds) of summed objectives, ``best[design]``
    the design's summed objective (best of the restarts). For the held and the joint
    design: the share of the gap static → per-task reconfiguration that only
    reorientation closes (1 − the share gain scheduling closes), for every
    combination of one restart of each of the three designs (restarts of different
    designs are not paired by their seed number: each is one draw of its method).
    """
    out = {}
    for key in ("static_held", "static_joint"):
        seeds = [_share(s, f, r) for s in per_seed["static_mission"] for f in per_seed[key]
                 for r in per_seed["reconfigured_robust"]]
        v = np.asarray(seeds, dtype=float)
        v = v[np.isfinite(v)]
        nan = float("nan")
        out[key] = {"best": _share(best["static_mission"], best[key],
                                   best["reconfigured_robust"]),
                    "seeds": seeds, "mean": float(v.mean()) if v.size else nan,
                    "std": float(v.std(ddof=1)) if v.size > 1 else nan,
                    "min": float(v.min()) if v.size else nan,
                    "max": float(v.max()) if v.size else nan}
    return out


def _significance(per_seed, per_plant):
    """Fixed-angle designs against per-task reconfiguration: over seeds and over plants.

    Two-sided Mann-Whitney U of the summed nominal objectives over the restarts'
    seeds, and a two-sided Wilcoxon signed-rank test of the per-plant objectives
    over every task's test plants (the best designs, paired by plant).
    """
    out = {}
    rec_seeds = np.asarray(per_seed["reconfigured_robust"])
    rec_plants = np.concatenate(per_plant["reconfigured_robust"])
    for key in ("static_mission", "static_held", "static_joint"):
        a = np.asarray(per_seed[key])
        p_seeds = float(mannwhitneyu(a, rec_seeds, alternative="two-sided").pvalue) \
            if a.size > 1 else float("nan")
        b = np.concatenate(per_plant[key])
        d = b - rec_plants
        p_plants = float(wilcoxon(b, rec_plants).pvalue) if np.any(d != 0) else 1.0
        out[key] = {"p_seeds": p_seeds, "p_plants": p_plants,
                    "plants_better": int(np.sum(d > 0)), "plants": int(d.size),
                    "winner": ("per-task reconfiguration" if p_plants < 0.05 and np.median(d) > 0
                               else (key if p_plants < 0.05 else "tie"))}
    return out


def _stress_coordinates(stress, vehicle):
    """How far out each stress plant is on each axis, in [0, 1] of the stress block's extent.

    Parameter groups: the largest |factor − 1| over DOF (thrusters) over the half-width;
    current error: |error| over the bound's norm; thrust lag: |ln factor| over the
    largest |ln| of its range. Sensor noise is the same on every plant and the servo
    rate does not act on a task flown as the mission flies it. Returns {axis: (K,) array}.
    """
    st = vehicle.stress
    b = st.block
    m = stress.members
    out = {}
    for g, attr in (("added_mass", "added_mass"), ("linear_damping", "linear_damping"),
                    ("quadratic_damping", "quadratic_damping"), ("mass", "mass"),
                    ("thrust_coefficient", "thrust")):
        h = getattr(b, g)
        out[g] = np.array([np.max(np.abs(np.atleast_1d(getattr(p, attr)) - 1.0)) / h
                           if h > 0 else 0.0 for p in m])
    norm = float(np.linalg.norm(b.current_error))
    out["current_error"] = np.array([np.linalg.norm(p.current_error) / norm if norm else 0.0
                                     for p in m])
    for axis, attr, rng in (("thrust_time_constant", "time_constant", st.time_constant),):
        top = max(abs(math.log(rng[0])), abs(math.log(rng[1])))
        out[axis] = np.array([abs(math.log(getattr(p, attr))) / top if top else 0.0
                              for p in m])
    return out


def _attribution(table, key, tasks, coords):
    """Medians of the stress plants ``key`` lost and of all of them, per axis."""
    lost = [i for t in tasks for i in table[t.name][key]["stress_lost_plants"]]
    if not lost:
        return None
    return {axis: {"lost_median": float(np.median(c[lost])), "all_median": float(np.median(c)),
                   "lost_min": float(np.min(c[lost]))} for axis, c in coords.items()}


def _previous_angles(configs, tasks):
    """Per task the thruster angles it starts from: the previous task's (None: the first)."""
    out, prev = {}, None
    for t in tasks:
        c = configs[t.name]
        out[t.name] = prev
        prev = np.r_[c.azimuth, c.elevation]
    return out


def breaks(res):
    """Per design the first sweep level at which each axis loses a plant, and where not.

    From a results dict's ``sweep`` and nominal figures: tasks already lost on the
    nominal plant are left out of the search (and named); an axis that loses nothing
    up to the last level is None. Returns ``{design: {"nominal_lost": [tasks],
    "axes": {axis: level or None}}}``.
    """
    levels = res["settings"]["stress"]["sweep_levels"]
    out = {}
    for key, per_task in res["sweep"].items():
        lost = [t for t in per_task if res["designs"][t][key]["nominal_lost"]]
        rest = [t for t in per_task if t not in lost]
        axes = {}
        for axis in SWEEP_AXES:
            axes[axis] = next((lam for lam in levels
                               if any(per_task[t][axis][f"{lam:g}"]["lost"] for t in rest)),
                              None)
        out[key] = {"nominal_lost": lost, "axes": axes}
    return out


def study(args, log=print, mission=None):
    """Run everything (on ``mission``, else ``args.mission``); return the JSON-ready results."""
    mission = mission or load_mission(args.mission)
    load_start = list(os.getloadavg())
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
    stress = stress_set(vehicle, args.stress_draws) if args.stress_draws else None
    plan = sweep(vehicle) if stress is not None else None
    wide = (dataclasses.replace(vehicle, uncertainty=vehicle.stress.block)
            if vehicle.stress is not None else None)
    wide_selector = selection_plants(wide, robust) if wide is not None else None
    seeds = range(args.seeds)
    designs = {t.name: {} for t in tasks}
    runs = {t.name: {} for t in tasks}
    per_seed = {}  # design: [summed nominal objective per seed]
    score_r = {t.name: _robust_score(vehicle, t, robust, selector) for t in tasks}
    score_n = {t.name: _nominal_score(vehicle, t, robust) for t in tasks}
    for task in tasks:
        d = designs[task.name]
        d["rsm_fixed"] = fixed
        if "vectored_hand" in vehicle.configurations:
            d["vectored_hand"] = vehicle.configuration("vectored_hand")
        tuned, _ = _best_of([gains_only(vehicle, task, fixed, dataclasses.replace(robust,
                                                                                  seed=s))
                             for s in seeds], score_r[task.name])
        d["fixed_angles_tuned"] = tuned.best.renamed(f"{task.name}_fixed_angles_tuned")
        nom, _ = _best_of([optimize(vehicle, task, fixed, dataclasses.replace(nominal, seed=s))
                           for s in seeds], score_n[task.name])
        d["reconfigured_nominal"] = nom.best.renamed(f"{task.name}_nominal")
        robs = [optimize(vehicle, task, fixed, dataclasses.replace(robust, seed=s))
                for s in seeds]
        rob, _ = _best_of(robs, score_r[task.name])
        d["reconfigured_robust"] = rob.best.renamed(f"{task.name}_robust")
        per_seed.setdefault("reconfigured_robust", []).append(
            [score_n[task.name](r.best) for r in robs])
        if wide is not None:
            w, _ = _best_of([optimize(wide, task, fixed, dataclasses.replace(robust, seed=s))
                             for s in seeds], _robust_score(wide, task, robust, wide_selector))
            d["reconfigured_wide"] = w.best.renamed(f"{task.name}_wide")
        runs[task.name] = {"nominal": nom, "robust": rob, "tuned": tuned}
        log(f"{task.name}: designs found")
    statics = [optimize_static(vehicle, tasks, fixed, dataclasses.replace(robust, seed=s))
               for s in seeds]

    def mission_score(configs):
        return sum(score_r[t.name](c) for t, c in zip(tasks, configs, strict=True))

    static, _ = _best_of(statics, lambda c: mission_score([c] * len(tasks)))
    per_seed["static_mission"] = [[score_n[t.name](r.best) for r in statics] for t in tasks]
    held_runs = {}
    for task in tasks:
        designs[task.name]["static_mission"] = static.best
        held_runs[task.name] = [gains_only(vehicle, task, static.best,
                                           dataclasses.replace(robust, seed=s)) for s in seeds]
        best, _ = _best_of(held_runs[task.name], score_r[task.name])
        designs[task.name]["static_held"] = best.best.renamed(f"{task.name}_static_held")
    per_seed["static_held"] = [[score_n[t.name](r.best) for r in held_runs[t.name]]
                               for t in tasks]
    log("static design and its per-task gains found")
    held = [designs[t.name]["static_held"] for t in tasks]
    joints = [optimize_joint(vehicle, tasks, [held, [static.best] * len(tasks)],
                             dataclasses.replace(robust, seed=s)) for s in seeds]
    scores = [mission_score(j.configs) for j in joints]
    joint = joints[int(np.argmin(scores))]
    for t, c in zip(tasks, joint.configs, strict=True):
        designs[t.name]["static_joint"] = c
    per_seed["static_joint"] = [[score_n[t.name](j.configs[i]) for j in joints]
                                for i, t in enumerate(tasks)]
    # Restarts whose answer is the held design itself (the search found nothing better).
    joint_is_held = sum(all(np.array_equal(c.to_vector(), h.to_vector())
                            for c, h in zip(j.configs, held, strict=True)) for j in joints)
    log("joint fixed-angle design found")

    table = {}
    starts = {key: _previous_angles({t.name: designs[t.name][key] for t in tasks}, tasks)
              for key, _ in DESIGNS if all(key in designs[t.name] for t in tasks)}
    sweeps = {}
    for task in tasks:
        table[task.name] = {}
        for key, _ in DESIGNS:
            if key in designs[task.name]:
                config = designs[task.name][key]
                a0 = starts.get(key, {}).get(task.name)
                row = score_design(vehicle, task, config, robust, tests, stress, a0)
                row["configuration"] = config_summary(config)
                table[task.name][key] = row
                if plan is not None:
                    sweeps.setdefault(key, {})[task.name] = score_sweep(
                        vehicle, task, config, robust, plan, a0)
    log("designs scored")
    energy = {}
    for key, _ in DESIGNS:
        rows = [table[t.name][key] for t in tasks if key in table[t.name]]
        if len(rows) == len(tasks):
            energy[key] = {"nominal": sum(r["nominal_energy"] for r in rows),
                           "test_mean": sum(r["test_mean_energy"] for r in rows)}
            if stress is not None:
                energy[key]["stress_mean"] = sum(r["stress_mean_energy"] for r in rows)
    summed = {k: [float(np.sum(v)) for v in np.asarray(per_seed[k]).T] for k in SHARE_DESIGNS}
    best_sum = {k: sum(table[t.name][k]["objective"] for t in tasks) for k in SHARE_DESIGNS}
    best_test = {k: sum(table[t.name][k]["test_mean_objective"] for t in tasks)
                 for k in SHARE_DESIGNS}
    per_plant = {k: [plant_objectives(vehicle, t, designs[t.name][k], robust, tests)
                     for t in tasks] for k in SHARE_DESIGNS}
    shares = {"nominal": _shares(summed, best_sum),
              "test_mean": {k: _share(best_test["static_mission"], best_test[k],
                                      best_test["reconfigured_robust"])
                            for k in ("static_held", "static_joint")},
              "per_seed_objective": summed, "objective": best_sum,
              "test_mean_objective": best_test,
              "significance": _significance(summed, per_plant),
              "joint_restarts_answering_held": int(joint_is_held),
              "joint_restarts": len(joints)}
    attribution = {}
    if stress is not None:
        coords = _stress_coordinates(stress, vehicle)
        attribution = {k: _attribution(table, k, tasks, coords) for k in starts}
    comparison = {}
    for task in tasks:
        values, traces = _compare(vehicle, task, fixed, robust, args.compare_seeds, log)
        comparison[task.name] = {"values": values, "verdict": _verdict(values),
                                 "traces": traces}
    budget = args.population * args.generations
    stress_settings = None
    if stress is not None:
        st = vehicle.stress
        stress_settings = {"plants": stress.size, "block": dataclasses.asdict(st.block),
                           "thrust_time_constant": list(st.time_constant),
                           "servo_rate": list(st.servo_rate),
                           "sweep_levels": list(plan.levels),
                           "sweep_values": {a: {f"{lam:g}": plan.values[(a, lam)]
                                                for lam in plan.levels} for a in SWEEP_AXES}}
    return {"mission": mission.name, "vehicle": vehicle.name, "tasks": [t.name for t in tasks],
            "settings": {"population": args.population, "generations": args.generations,
                         "ensemble": args.ensemble, "seeds": args.seeds,
                         "compare_seeds": args.compare_seeds,
                         "test_plants": tests.size,
                         "uncertainty": dataclasses.asdict(vehicle.uncertainty),
                         "stress": stress_settings,
                         "budget": {"per_task_candidates": budget,
                                    "mission_candidates": budget,
                                    "joint_evaluations": joint.evaluations}},
            "designs": table, "mission_energy": energy, "shares": shares,
            "sweep": sweeps, "stress_attribution": attribution,
            "comparison": comparison,
            "meta": {"written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                     "machine": f"{platform.machine()}, {os.cpu_count()} cores",
                     "load_average_start": load_start,
                     "load_average_end": list(os.getloadavg())}}


def _mean_std(values):
    v = np.asarray(values, dtype=float)
    return f"{v.mean():.3f} ± {v.std(ddof=1) if v.size > 1 else 0.0:.3f}"


def _pct(new, old):
    return (new - old) / old if old else float("nan")


def _cm(x):
    return f"{100 * x:.2f}"


def _fmt_share(v):
    return "n/a" if not math.isfinite(v) else f"{100 * v:.0f} %"


def _vec(v):
    """A vector as text, the same from the study's tuples and the JSON's lists."""
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


def _points(v):
    return "n/a" if not math.isfinite(v) else f"{100 * v:.0f} points"


def _sweep_cell(res, key, axis):
    """The first level at which ``key`` loses a plant on the ``axis`` sweep, as text."""
    b = res["breaks"][key]
    rest = [t for t in res["sweep"][key] if t not in b["nominal_lost"]]
    if not rest:
        return "lost on the nominal plant"
    lam = b["axes"][axis]
    if lam is None:
        top = res["settings"]["stress"]["sweep_levels"][-1]
        return f"holds to {top:g}×"
    value = res["settings"]["stress"]["sweep_values"][axis][f"{lam:g}"]
    lost = sum(res["sweep"][key][t][axis][f"{lam:g}"]["lost"] for t in rest)
    plants = sum(res["sweep"][key][t][axis][f"{lam:g}"]["plants"] for t in rest)
    return f"{lam:g}× ({value}): {lost} of {plants}"


def _first_axis(res, key, skip=()):
    """The axes (but ``skip``) that break ``key`` at the lowest sweep level, and that level."""
    b = {a: v for a, v in res["breaks"][key]["axes"].items() if a not in skip}
    levels = [v for v in b.values() if v is not None]
    if not levels:
        return [], None
    lo = min(levels)
    return [a for a, v in b.items() if v == lo], lo


def _header(res, wall):
    s = res["settings"]
    lines = [
        "# What per-task reconfiguration buys, measured on plants unlike the model",
        "",
        f"Mission `{res['mission']}`, vehicle `{res['vehicle']}`; written by `auv-reconfig "
        f"results` on {res['meta']['written']} ({res['meta']['machine']}, load average "
        f"{res['meta']['load_average_start'][0]:.1f} at the start, "
        f"{res['meta']['load_average_end'][0]:.1f} at the end), {wall:.0f} s. "
        f"GA: population {s['population']}, {s['generations']} generations; robust scoring "
        f"on K = {s['ensemble']} plants (Latin hypercube over the uncertainty block, worst "
        "corners added at 2/3 of the run, the answer checked on every corner); every GA "
        f"design is the best of {s['seeds']} restarts.",
        "",
        "Budgets: every per-task design searches "
        f"{s['population']} × {s['generations']} candidates per task; the static design "
        f"{s['population']} × {s['generations']} candidates each flown on every task (the "
        "same rollouts). *Held*: the static design's angles, gains, integral gains and "
        "tracking point re-tuned per task by the robust GA at the per-task budget. *Joint*: "
        "one angle set and per-task gains in one genome (the angles shared, 21 genes per "
        "task), the robust GA (with the per-task runs' scenario augmentation and corner "
        "validation) on the sum of the task objectives at the static design's budget, its "
        "first population the held and the static design and steps around them (so it never "
        "scores worse than them on its selection plants); its search comes on top of "
        "theirs. *Stress block*: "
        "per-task reconfiguration by the robust GA with the design block widened to the "
        "stress block below.",
        "",
        "Test set: every corner of the vehicle's uncertainty block plus random draws with "
        f"sensor noise, {s['test_plants']} plants no search saw. Uncertainty block: "
        + ", ".join(f"{k} ±{v}" for k, v in s["uncertainty"].items()
                    if k in ("added_mass", "linear_damping", "quadratic_damping", "mass",
                             "thrust_coefficient"))
        + f", current-estimate error ±{_vec(s['uncertainty']['current_error'])} m/s.",
    ]
    st = s.get("stress")
    if st:
        b = st["block"]
        lines += [
            "",
            f"Stress set: {st['plants']} plants beyond the design block (uniform draws from "
            "their own seed inside the vehicle's `stress:` block: "
            + ", ".join(f"{k} ±{v}" for k, v in b.items()
                        if k in ("added_mass", "linear_damping", "quadratic_damping", "mass",
                                 "thrust_coefficient"))
            + f", current-estimate error ±{_vec(b['current_error'])} m/s, sensor noise σ "
            f"{100 * b['sensor_noise']['position']:.0f} cm / "
            f"{math.degrees(b['sensor_noise']['attitude']):.1f}°, thrust lag × "
            f"{st['thrust_time_constant'][0]:g}–{st['thrust_time_constant'][1]:g}, servo rate "
            f"× {st['servo_rate'][0]:g}–{st['servo_rate'][1]:g}). Each task is flown as the "
            "mission flies it: the supervisor starts a task once the servos have turned the "
            "thrusters to its angles, so they hold from t = 0. A reconfigured design is also "
            "flown without waiting: every task after the first starts with the previous "
            "task's angles and the servos slewing (rate-limited first order, as the "
            "simulator's) at the plant's servo rate; the first task's configuration is set "
            "before departure.",
        ]
    lines += [
        "Lost control: diverged, RMS > 0.1 m, > 50 % of steps saturated, or |roll|, "
        "|pitch| > 30°. RMS at the tracking point; bow: the nose's error.",
        "",
    ]
    return lines


def _task_tables(res):
    lines = []
    stress = res["settings"].get("stress") is not None
    for task in res["tasks"]:
        head = ("| design | nominal rms cm | nominal energy J | objective | test mean rms cm "
                "| test worst rms cm | test worst bow cm | lost (of plants) |")
        rule = "|---|---|---|---|---|---|---|---|"
        if stress:
            head += (" stress mean rms cm | stress p95 rms cm | stress worst rms cm | "
                     "stress lost |")
            rule += "---|---|---|---|"
        lines += [f"## {task}", "", head, rule]
        for key, label in DESIGNS:
            r = res["designs"][task].get(key)
            if r is None:
                continue
            line = (f"| {label} | {_cm(r['nominal_rms'])} | {r['nominal_energy']:.0f} | "
                    f"{r['objective']:.3f} | {_cm(r['test_mean_rms'])} | "
                    f"{_cm(r['test_worst_rms'])} | {_cm(r['test_worst_rms_bow'])} | "
                    f"{r['lost']} of {r['test_plants']} |")
            if stress:
                line += (f" {_cm(r['stress_mean_rms'])} | {_cm(r['stress_p95_rms'])} | "
                         f"{_cm(r['stress_worst_rms'])} | {r['stress_lost']} of "
                         f"{r['stress_plants']} |")
            lines.append(line)
        lines.append("")
    return lines


def _energy_table(res):
    e = res["mission_energy"]
    stress = res["settings"].get("stress") is not None
    lines = ["## Mission energy", "",
             "| design | nominal J | mean over the test set J |"
             + (" mean over the stress set J |" if stress else ""),
             "|---|---|---|" + ("---|" if stress else "")]
    for key, label in DESIGNS:
        if key in e:
            lines.append(f"| {label} | {e[key]['nominal']:.0f} | {e[key]['test_mean']:.0f} |"
                         + (f" {e[key]['stress_mean']:.0f} |" if stress else ""))
    lines.append("")
    return lines


def _sum(res, key, field):
    return sum(res["designs"][t][key][field] for t in res["tasks"])


def _verdicts(res):
    """The plain-words paragraphs: static vs per-task, gains vs angles, beyond the block."""
    tasks = res["tasks"]
    e = res["mission_energy"]
    lines = []
    if "static_mission" in e and "reconfigured_robust" in e:
        st, rc = e["static_mission"], e["reconfigured_robust"]
        o_static, o_rec = _sum(res, "static_mission", "objective"), \
            _sum(res, "reconfigured_robust", "objective")
        worst = max(res["designs"][t]["reconfigured_robust"]["test_worst_rms"] for t in tasks)
        lost = _sum(res, "reconfigured_robust", "lost")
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
    sh = res.get("shares")
    if sh and all(k in e for k in SHARE_DESIGNS):
        o = sh["objective"]
        n = sh["nominal"]
        sig = sh["significance"]
        plants = sum(res["designs"][t]["reconfigured_robust"]["test_plants"] for t in tasks)
        lost = {k: _sum(res, k, "lost") for k in SHARE_DESIGNS}
        j, h = n["static_joint"], n["static_held"]
        seeds = len(sh["per_seed_objective"]["static_mission"])
        lines += [
            "**Reorientation or gain scheduling?** A vehicle with fixed thrusters can still "
            "switch gains per task. Summed nominal objective: static "
            f"{o['static_mission']:.3f}, static angles with per-task gains held "
            f"{o['static_held']:.3f} and joint {o['static_joint']:.3f}, per-task "
            f"reconfiguration {o['reconfigured_robust']:.3f}; mission energy "
            f"{e['static_mission']['nominal']:.0f}, {e['static_held']['nominal']:.0f}, "
            f"{e['static_joint']['nominal']:.0f} and {e['reconfigured_robust']['nominal']:.0f}"
            " J. Of the gap between the static design and per-task reconfiguration, "
            f"reorientation accounts for {_fmt_share(j['best'])} beyond the joint fixed-angle "
            f"design ({_fmt_share(j['mean'])} ± {_points(j['std'])} over the {len(j['seeds'])}"
            f" combinations of the three designs' {seeds} restarts, "
            f"{_fmt_share(j['min'])}–{_fmt_share(j['max'])}) and "
            f"{_fmt_share(h['best'])} beyond the held one ({_fmt_share(h['mean'])} ± "
            f"{_points(h['std'])}); gain scheduling closes the rest "
            f"({_fmt_share(1 - j['best'])} with the joint design). On the test set's mean "
            "objective reorientation's share is "
            f"{_fmt_share(sh['test_mean']['static_joint'])} (joint) and "
            f"{_fmt_share(sh['test_mean']['static_held'])} (held). Control lost on "
            f"{lost['static_joint']} (joint), {lost['static_held']} (held), "
            f"{lost['static_mission']} (static) and {lost['reconfigured_robust']} "
            f"(per-task) of {plants} test task-plants. Per-task reconfiguration against the "
            "joint design: better on "
            f"{sig['static_joint']['plants_better']} of {sig['static_joint']['plants']} test "
            f"task-plants, Wilcoxon signed-rank p = {sig['static_joint']['p_plants']:.2g}; "
            f"over the {seeds} seeds' summed objectives Mann-Whitney p = "
            f"{sig['static_joint']['p_seeds']:.2g}"
            + (" (three seeds against three cannot reach p < 0.05: the smallest two-sided p "
               "is 0.1)" if seeds == 3 else "")
            + f". Who wins: {_winner_text(sig['static_joint'])}.",
            ""]
        same = sh.get("joint_restarts_answering_held", 0)
        runs = sh.get("joint_restarts", 0)
        if same == runs and runs:
            lines += [
                f"The joint search answered the held design itself in all {runs} restarts: "
                "the angle sets it found score better on its own search plants but worse once "
                "every corner of the block is added, so at this budget choosing the angles "
                "knowing the gains will be re-tuned buys nothing over the static design's "
                "angles with re-tuned gains.", ""]
        elif same:
            lines += [
                f"The joint search answered the held design itself in {same} of its {runs} "
                "restarts (the angle sets they found scored better on their own search plants "
                "but worse once every corner of the block was added); "
                + ("the other" if runs - same == 1 else "the others") + " found angles "
                "that, chosen knowing the gains are re-tuned per task, lower the summed "
                f"nominal objective from {o['static_held']:.3f} to {o['static_joint']:.3f} "
                f"({_pct(o['static_joint'], o['static_held']):+.0%}) and the mission energy "
                f"from {e['static_held']['nominal']:.0f} to "
                f"{e['static_joint']['nominal']:.0f} J.", ""]
    return lines


def _winner_text(sig):
    if sig["winner"] == "per-task reconfiguration":
        return "per-task reconfiguration (significant over the plants)"
    if sig["winner"] == "tie":
        return "no significant difference over the plants"
    return "the fixed-angle design (significant over the plants)"


def _stress_text(res):
    if not res["settings"].get("stress"):
        return []
    tasks = res["tasks"]
    st = res["settings"]["stress"]
    lines = ["## Beyond the design block", ""]
    keys = [k for k, _ in DESIGNS if all(k in res["designs"][t] for t in tasks)]
    labels = dict(DESIGNS)
    plants = sum(res["designs"][t][keys[0]]["stress_plants"] for t in tasks)
    parts = []
    for k in ("static_mission", "static_joint", "reconfigured_robust", "reconfigured_wide"):
        if k in keys:
            worst = max(res["designs"][t][k]["stress_worst_rms"] for t in tasks)
            p95 = max(res["designs"][t][k]["stress_p95_rms"] for t in tasks)
            lost = _sum(res, k, "stress_lost")
            per = ", ".join(f"{t} {res['designs'][t][k]['stress_lost']}" for t in tasks)
            parts.append(f"{labels[k]}: {lost} of {plants} task-plants lost ({per}), worst "
                         f"{_cm(worst)} cm, task p95 up to {_cm(p95)} cm")
    lines += ["On the stress set — " + "; ".join(parts) + ".", ""]
    far = []
    for k in ("static_mission", "static_joint", "reconfigured_robust", "reconfigured_wide"):
        a = res.get("stress_attribution", {}).get(k)
        if a:
            axis = max(a, key=lambda x: a[x]["lost_median"] - a[x]["all_median"])
            far.append(f"{labels[k]}: {axis.replace('_', ' ')} (lost plants' median "
                       f"{a[axis]['lost_median']:.2f} of the stress extent, all plants' "
                       f"{a[axis]['all_median']:.2f})")
    if far:
        lines += ["The lost stress plants lie furthest out, against the whole set, on: "
                  + "; ".join(far) + ".", ""]
    slewing = [k for k in keys if any(res["designs"][t][k].get("slews") for t in tasks)]
    if slewing:
        lines += ["**Reconfiguring without waiting for the servos.** The mission starts a task "
                  "only once the servos have turned the thrusters to its angles (the columns "
                  "above); a slower servo then costs time between tasks. Started at once "
                  "instead, the servos still slewing from the previous task's angles at each "
                  "stress plant's rate:", "",
                  "| design | task | largest angle change ° | slew s (rated / slowest servo) "
                  "| stress lost, waiting | stress lost, not waiting | worst rms cm, not "
                  "waiting |", "|---|---|---|---|---|---|---|"]
        for k in slewing:
            for t in tasks:
                r = res["designs"][t][k]
                if r.get("slews"):
                    lines.append(f"| {labels[k]} | {t} | {r['slew_deg']:.0f} | "
                                 f"{r['slew_time_rated']:.1f} / {r['slew_time_slowest']:.1f} | "
                                 f"{r['stress_lost']} | {r['nowait_lost']} | "
                                 f"{_cm(r['nowait_worst_rms'])} |")
        lines.append("")
    lines += ["**Where the configurations stop holding.** One axis at a time, the others "
              "nominal, at levels "
              + ", ".join(f"{lam:g}" for lam in st["sweep_levels"])
              + " × the stress block's extent on that axis (servo-rate and lag factors: the "
              "range's ends raised to the level; the servo-rate axis flown without waiting for "
              "the servos, the others as the mission flies them; lost: plants lost over the "
              "tasks at the first level that loses any):", "",
              "| design | " + " | ".join(a.replace("_", " ") for a in SWEEP_AXES) + " |",
              "|---|" + "---|" * len(SWEEP_AXES)]
    for k in keys:
        if k in res["breaks"]:
            lost = res["breaks"][k]["nominal_lost"]
            note = (f" ({', '.join(lost)} lost on the nominal plant: the other tasks)"
                    if lost and len(lost) < len(tasks) else "")
            lines.append(f"| {labels[k]}{note} | "
                         + " | ".join(_sweep_cell(res, k, a) for a in SWEEP_AXES) + " |")
    lines.append("")
    plain = []
    for k in ("static_mission", "static_joint", "reconfigured_robust", "reconfigured_wide"):
        if k not in res["breaks"]:
            continue
        b = res["breaks"][k]
        text = f"{labels[k]}: "
        if len(b["nominal_lost"]) == len(tasks):
            plain.append(text + "lost on the nominal plant already")
            continue
        if b["nominal_lost"]:
            text += f"{', '.join(b['nominal_lost'])} lost on the nominal plant already; "
        axes, lam = _first_axis(res, k, skip=("servo_rate",))
        text += ("as the mission flies it " + ", ".join(a.replace("_", " ") for a in axes)
                 + f" first, at {lam:g}× ("
                 + "; ".join(st["sweep_values"][a][f"{lam:g}"] for a in axes) + ")"
                 if axes else f"as the mission flies it no single axis up to "
                 f"{st['sweep_levels'][-1]:g}×")
        servo = b["axes"]["servo_rate"]
        if any(res["designs"][t][k].get("slews") for t in tasks):
            text += (f", without waiting for the servos the servo rate at {servo:g}× ("
                     f"{st['sweep_values']['servo_rate'][f'{servo:g}']} of the rated speed)"
                     if servo is not None else ", without waiting for the servos the servo "
                     f"rate breaks nothing up to {st['sweep_levels'][-1]:g}×")
        plain.append(text)
    lines += ["First to break, by design: " + "; ".join(plain) + ".", ""]
    e = res["mission_energy"]
    if "reconfigured_wide" in e:
        o_r, o_w = _sum(res, "reconfigured_robust", "objective"), \
            _sum(res, "reconfigured_wide", "objective")
        er, ew = e["reconfigured_robust"], e["reconfigured_wide"]
        lines += [
            "**What widening the design block costs.** Per-task reconfiguration designed on "
            "the stress block instead of the uncertainty block: summed nominal objective "
            f"{o_r:.3f} → {o_w:.3f} ({_pct(o_w, o_r):+.0%}), mission energy "
            f"{er['nominal']:.0f} → {ew['nominal']:.0f} J "
            f"({_pct(ew['nominal'], er['nominal']):+.0%}) nominal, {er['test_mean']:.0f} → "
            f"{ew['test_mean']:.0f} J over the test set and "
            f"{er['stress_mean']:.0f} → {ew['stress_mean']:.0f} J over the stress set; stress "
            f"plants lost {_sum(res, 'reconfigured_robust', 'stress_lost')} → "
            f"{_sum(res, 'reconfigured_wide', 'stress_lost')}, test plants lost "
            f"{_sum(res, 'reconfigured_robust', 'lost')} → "
            f"{_sum(res, 'reconfigured_wide', 'lost')}. Per task (nominal RMS; stress plants "
            "lost): " + "; ".join(
                f"{t} {_cm(res['designs'][t]['reconfigured_robust']['nominal_rms'])} → "
                f"{_cm(res['designs'][t]['reconfigured_wide']['nominal_rms'])} cm, "
                f"{res['designs'][t]['reconfigured_robust']['stress_lost']} → "
                f"{res['designs'][t]['reconfigured_wide']['stress_lost']}" for t in tasks)
            + ".", ""]
    return lines


def markdown(res, wall):
    """The study's text (from the JSON-ready results alone: ``--render`` writes it again)."""
    s = res["settings"]
    tasks = res["tasks"]
    if s.get("stress") and "sweep" in res:
        res = dict(res, breaks=breaks(res))
    lines = _header(res, wall) + _task_tables(res) + _energy_table(res) + _verdicts(res) \
        + _stress_text(res)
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
    p.add_argument("--stress-draws", type=bounded(int, 0, 4096), default=192,
                   help="plants of the stress set beyond the design block (0: none)")
    p.add_argument("--tasks", nargs="*", default=None, help="only these tasks")
    p.add_argument("--render", metavar="JSON", default=None,
                   help="no study: write the report of an earlier run's reconfiguration.json "
                        "again into --output-dir (after a change of its text; the plot stays)")
    args = p.parse_args(argv)
    if args.render:
        return _render(Path(args.render), Path(args.output_dir))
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
    if res["settings"].get("stress"):
        slim["breaks"] = breaks(slim)
    (out / "reconfiguration.json").write_text(json.dumps(slim, indent=2))
    print(f"wrote {out / 'reconfiguration.md'}, {out / 'reconfiguration.json'} and "
          f"{out / 'convergence.png'} ({wall:.0f} s)")
    return 0


def _render(path, out):
    """Write ``reconfiguration.md`` (and the JSON's derived ``breaks``) of a run's JSON again."""
    try:
        res = json.loads(path.read_text())
        wall = float(res["wall_time_s"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--render: {path} is not a reconfiguration.json ({exc})") from None
    out.mkdir(parents=True, exist_ok=True)
    res.pop("breaks", None)
    if res["settings"].get("stress"):
        res["breaks"] = breaks(res)
    (out / "reconfiguration.md").write_text(markdown(res, wall))
    (out / "reconfiguration.json").write_text(json.dumps(res, indent=2))
    print(f"wrote {out / 'reconfiguration.md'} and {out / 'reconfiguration.json'} from {path}")
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig results``."""
    return run_command("auv-reconfig results", results, sys.argv[1:] if argv is None else argv)
