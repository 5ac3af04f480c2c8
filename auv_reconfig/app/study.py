"""``auv-reconfig study``: every point of a design study as a task on Dask distributed.

``auv-reconfig study config/studies/ci_small.yaml`` reads the study file
(``core.study``), starts a Dask ``LocalCluster`` bound to 127.0.0.1 with one
single-threaded worker process per core (no dashboard: nothing listens on any
other interface), or joins an existing cluster with ``--scheduler
tcp://host:port``, and submits one task per point not computed yet.

Every worker loads the compiled kernels once, when it starts (a worker plugin;
a worker the nanny restarts loads them again), and runs numba on one thread.
As each point finishes its result is written, on the machine that runs this
command, to ``<output>/points/<id>.json`` and appended to ``points.csv``; so
an interrupted study resumes where it stopped and a finished point is never
computed again. A worker that dies while it runs a point costs only that
attempt: the scheduler gives the point to another worker (or to the one the
nanny starts in its place), up to ``distributed.scheduler.allowed-failures``
times. A point's result depends on its own seed alone (``core.study``), so
which worker ran it, and how many there were, changes nothing.

At the end ``summary.md`` gives a designer the best design per objective, the
Pareto front of tracking against energy across the points, the sensitivity of
the objective to each axis, and ``pareto.png`` and ``sensitivity.png``.
"""

import contextlib
import csv
import dataclasses
import json
import math
import os
import platform
import signal
import sys
import time
from pathlib import Path

from auv_reconfig.app.cluster import WarmKernels, cores, dask_client, kernels_loaded
from auv_reconfig.app.common import Parser, UsageError, bounded, run_command
from auv_reconfig.core.files import write_atomic
from auv_reconfig.core.study import (
    DESIGNS,
    best_points,
    figure,
    gain,
    load_study,
    main_design,
    pareto_front,
    sensitivity,
    solve,
    tracking_energy,
)

POINTS = "points"
TABLE = "points.csv"
# Fault injection for the tests: the first point to start on any worker writes this
# file (its id and the worker's pid) and kills its own worker process.
KILL_ONCE_ENV = "AUV_RECONFIG_STUDY_KILL_ONCE"
# Interruption for the tests: every point but the first to start waits until this
# file exists, so a study is certainly interrupted with points left to compute.
HOLD_ENV = "AUV_RECONFIG_STUDY_HOLD"
DESIGN_LABELS = {"baseline": "the vehicle's fixed design",
                 "reconfigured": "per-task reconfiguration (robust GA)",
                 "static": "best static configuration for the mission (robust GA)"}
FIGURES = ("objective", "rms", "energy", "test_mean_rms", "test_worst_rms", "test_energy",
           "lost")
BEST = {"objective": ("summed objective J", 1.0, ".3f"),
        "rms": ("mission RMS, nominal plant, cm", 100.0, ".2f"),
        "energy": ("mission energy, nominal plant, kJ", 1e-3, ".2f"),
        "test_worst_rms": ("worst RMS over the test set, cm", 100.0, ".2f"),
        "lost": ("lost control (task-plant pairs of the test set)", 1.0, ".0f")}

def _kill_once(point_id):
    marker = os.environ.get(KILL_ONCE_ENV)
    if not marker:
        return
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.write(fd, f"{point_id} {os.getpid()}\n".encode())
    os.close(fd)
    os.kill(os.getpid(), signal.SIGKILL)


def _hold():
    gate = os.environ.get(HOLD_ENV)
    if not gate:
        return
    try:
        os.close(os.open(f"{gate}.first", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return  # the first point runs
    except FileExistsError:
        pass
    while not os.path.exists(gate):
        time.sleep(0.05)


def run_point(problem):
    """One point on a worker: its result (``core.study.solve``) and how it ran."""
    import numba

    _kill_once(problem.point.id)
    _hold()
    # Thread-local in numba: set in the thread that runs the point.
    numba.set_num_threads(1)
    t0, c0 = time.perf_counter(), time.thread_time()
    result = solve(problem)
    cpu = time.thread_time() - c0  # numba on one thread: this thread's CPU is the point's
    try:
        from distributed import get_worker

        address = get_worker().address
    except ValueError:
        address = ""
    return result, {"wall_s": time.perf_counter() - t0, "cpu_s": cpu, "pid": os.getpid(),
                    "host": platform.node(), "worker": address,
                    "kernels_loaded": kernels_loaded()}



# -- files ---------------------------------------------------------------------------------




def load_done(out, study):
    """Results already written in ``out`` for ``study``, by point id.

    A file that does not parse (cut short) is not a result; one of another
    study (another budget, compute list, seed, task list or file content)
    raises UsageError rather than be mixed with this one.
    """
    done = {}
    ids = {p.id for p in study.points()}
    for path in sorted((Path(out) / POINTS).glob("*.json")):
        try:
            doc = json.loads(path.read_text())
            result = doc["result"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if result.get("study_hash") != study.study_hash:
            raise UsageError(f"{out}: holds points of another study ({path.name}: study "
                             f"{result.get('study_hash')}, this one {study.study_hash}); "
                             "use another --output-dir")
        if path.stem in ids:
            done[path.stem] = doc
    return done


def _columns(study):
    cols = ["id", *(a.name for a in study.axes), "point_seed", "vehicle"]
    figs = [f for f in FIGURES if "robustness" in study.compute or not f.startswith(
        ("test_", "lost"))]
    cols += [f"{d}_{f}" for d in DESIGNS if d in study.compute for f in figs]
    if "reconfigured" in study.compute and "static" in study.compute:
        cols.append("reconfiguration_gain")
    return cols + ["wall_s", "cpu_s", "worker_pid"]


def _row(study, doc):
    r, run = doc["result"], doc["run"]
    row = {"id": r["id"], **r["axes"], "point_seed": r["seed"], "vehicle": r["vehicle"]}
    for d in DESIGNS:
        for f in FIGURES:
            v = figure(r, d, f)
            row[f"{d}_{f}"] = int(v) if f == "lost" and math.isfinite(v) else v
    row["reconfiguration_gain"] = gain(r)
    row["wall_s"] = round(run["wall_s"], 3)
    row["cpu_s"] = round(run["cpu_s"], 3) if "cpu_s" in run else ""
    row["worker_pid"] = run["pid"]
    return [row.get(c, "") for c in _columns(study)]


def write_table(study, out, docs):
    """``points.csv`` of ``docs`` (id: point document) in grid order."""
    lines = [_columns(study)] + [_row(study, docs[p.id]) for p in study.points()
                                 if p.id in docs]
    tmp = Path(out) / f".{TABLE}.tmp"
    with tmp.open("w", newline="") as fh:
        csv.writer(fh).writerows(lines)
    tmp.replace(Path(out) / TABLE)


def _study_doc(study):
    return {"name": study.name, "description": study.description, "source": study.source,
            "study_hash": study.study_hash, "seed": study.seed,
            "settings": dataclasses.asdict(study.settings), "draws": study.draws,
            "compute": list(study.compute), "tasks": list(study.tasks),
            "axes": [{"name": a.name, "kind": a.kind, "values": list(a.values),
                      "thrusters": list(a.thrusters), "along": a.along} for a in study.axes],
            "points": [{"id": p.id, "key": p.key, "seed": p.seed} for p in study.points()]}


# -- the run -------------------------------------------------------------------------------


def run_study(study, out, client=None, scheduler=None, workers=None, limit=None,
              progress=True, log=print):
    """Compute the points of ``study`` not yet in ``out``; write results and the summary.

    ``client``: a Dask Client to use (else one is made by ``dask_client`` from
    ``scheduler`` and ``workers``, and only if a point is left to compute);
    ``limit``: compute at most this many points now. Returns a dict with the
    counts ``total``, ``done_before``, ``computed``, ``failed`` and ``wall_s``.
    """
    from tqdm import tqdm

    out = Path(out)
    t0 = time.perf_counter()
    problems = study.problems()
    done = load_done(out, study)
    before = len(done)
    todo = [p for p in problems if p.point.id not in done]
    if limit is not None:
        todo = todo[:limit]
    log(f"study {study.name}: {len(problems)} points, {len(done)} done, {len(todo)} to compute")
    failed, computed, n_workers = [], 0, 0
    with contextlib.ExitStack() as stack:
        if todo and client is None:
            # Before anything is written: an unreachable scheduler leaves no trace.
            client = stack.enter_context(dask_client(scheduler, workers))
        (out / POINTS).mkdir(parents=True, exist_ok=True)
        write_atomic(out / "study.json", json.dumps(_study_doc(study), indent=1))
        write_table(study, out, done)
        if todo:
            first = todo[0]
            client.register_plugin(WarmKernels(first.vehicle, first.tasks[0]))
            computed = _compute(client, study, out, todo, done, failed, progress, log,
                                tqdm(total=len(problems), initial=len(done), unit="point",
                                     desc=study.name, file=sys.stderr,
                                     disable=not progress, dynamic_ncols=True))
            # The workers that computed a point now (a cluster may grow while it runs).
            n_workers = len({done[p.point.id]["run"]["worker"] for p in todo
                             if p.point.id in done})
    write_table(study, out, done)
    wall = time.perf_counter() - t0
    write_summary(study, out, done, {"computed": computed, "wall_s": wall,
                                     "workers": n_workers})
    if failed:
        log(f"study {study.name}: {len(failed)} points failed: "
            + "; ".join(f"{pid}: {why}" for pid, why in failed))
    return {"total": len(problems), "done_before": before, "computed": computed,
            "failed": len(failed), "done": len(done), "wall_s": wall}


def _compute(client, study, out, todo, done, failed, progress, log, bar):
    from distributed import as_completed

    futures = {client.submit(run_point, p, key=f"point-{study.study_hash}-{p.point.id}",
                             pure=False): p for p in todo}
    computed = 0
    table = (out / TABLE).open("a", newline="")
    writer = csv.writer(table)
    try:
        for future in as_completed(futures):
            p = futures[future]
            try:
                result, run = future.result()
            except Exception as exc:  # a failed point is reported, the others go on
                why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                failed.append((p.point.id, f"{type(exc).__name__}: {why}"))
                log(f"point {p.point.id} {p.point.key} failed: {type(exc).__name__}: {why}")
                continue
            doc = {"result": result, "run": run}
            write_atomic(out / POINTS / f"{p.point.id}.json",
                          json.dumps(doc, indent=1, sort_keys=True))
            done[p.point.id] = doc
            writer.writerow(_row(study, doc))
            table.flush()
            computed += 1
            bar.update(1)
            j = figure(result, main_design(study.compute), "objective")
            bar.set_postfix(J=f"{j:.3g}", s=f"{run['wall_s']:.1f}")
            if not progress:
                log(f"point {p.point.id} {p.point.key}: J {j:.4g} ({run['wall_s']:.1f} s)")
    finally:
        bar.close()
        table.close()
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
    return computed


# -- the summary ---------------------------------------------------------------------------


def _fmt(value, scale=1.0, spec=".3g"):
    return "—" if value is None or not math.isfinite(value) else format(value * scale, spec)


def _axis_label(a):
    if a.kind == "thruster_shift":
        return f"{a.name} ({', '.join(a.thrusters)} moved along {a.along}, m)"
    unit = {"current_speed": " (m/s)", "current_direction_deg": " (deg from north)"}
    return a.name + unit.get(a.kind, "")


def _point_text(study, result):
    return ", ".join(f"{a.name} {_value_text(result['axes'][a.name])}" for a in study.axes) \
        or "the one point"


def _value_text(v):
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, str) and v.endswith((".yaml", ".yml")):
        return Path(v).stem
    return str(v)


def markdown(study, results, meta):
    """The summary a designer reads (``results``: point results in grid order)."""
    s = study.settings
    design = main_design(study.compute)
    track, energy = tracking_energy(study.compute)
    on_test = "robustness" in study.compute
    tests = results[0]["test_plants"] if results else 0
    lines = [f"# Study `{study.name}`" + (f": {study.description}" if study.description
                                          else ""), "",
             f"Written by `auv-reconfig study {study.source}` on "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
             f"({platform.machine()}, {cores()} cores): {len(results)} of {study.size} points "
             f"({meta['computed']} computed in this run in {meta['wall_s']:.0f} s"
             + (f" on {meta['workers']} Dask workers" if meta["workers"] else "") + "). "
             f"Mission `{next(iter(study.missions.values())).name}`"
             + (f", tasks {', '.join(study.tasks)}" if study.tasks else ", every task")
             + f". Per point: GA population {s.population}, {s.generations} generations, "
             f"K = {s.ensemble} truth plants per candidate, validation {s.validate}"
             + (f", every design also scored on {tests} held-out test plants (every corner of "
                f"the uncertainty block and {study.draws} random draws)" if on_test else "")
             + f". A point's seed comes from the study seed {study.seed} and its axis values.",
             ""]
    if study.axes:
        lines += ["Axes: " + "; ".join(f"{_axis_label(a)}: "
                                       + ", ".join(_value_text(v) for v in a.values)
                                       for a in study.axes) + ".", ""]
    if len(results) < study.size:
        lines += [f"**Partial**: {study.size - len(results)} points are not computed yet; "
                  "run the same command again to compute them.", ""]
    if not results:
        return "\n".join(lines)
    lines += ["## Best designs per objective", "",
              f"Ranked: {DESIGN_LABELS[design]}; lower is better.", "",
              "| objective | best point | value |", "|---|---|---|"]
    best = best_points(results, design)
    for name, r in best.items():
        label, scale, spec = BEST[name]
        lines.append(f"| {label} | {_point_text(study, r)} | "
                     f"{_fmt(figure(r, design, name), scale, spec)} |")
    lines.append("")
    if "objective" in best:
        r = best["objective"]
        lines += [f"The configuration of the best point by J ({_point_text(study, r)}):", "",
                  "| task | azimuth deg | elevation deg | kp | kd | tracking point m |",
                  "|---|---|---|---|---|---|"]
        for task, row in r["designs"][design]["tasks"].items():
            c = row["configuration"]
            lines.append(f"| {task} | {_list(c['azimuth_deg'], '.1f')} | "
                         f"{_list(c['elevation_deg'], '.1f')} | {_list(c['kp'], '.2f')} | "
                         f"{_list(c['kd'], '.2f')} | {_list(c['tracking_point'], '.2f')} |")
        lines.append("")
    if "reconfigured" in study.compute and "static" in study.compute:
        g = [gain(r) for r in results]
        g = [v for v in g if math.isfinite(v)]
        if g:
            wins = sum(v > 0 for v in g)
            lines += ["## Per-task reconfiguration against the best static design", "",
                      f"Gain in the summed objective, 1 − J(reconfigured) / J(static): median "
                      f"{_median(g):+.0%}, from {min(g):+.0%} to {max(g):+.0%}; "
                      f"reconfiguration is better at {wins} of {len(g)} points.", ""]
    lines += _pareto_lines(study, results, track, energy, on_test)
    lines += _sensitivity_lines(study, results, design)
    lines += _points_lines(study, results, track, energy)
    return "\n".join(lines)


def _median(values):
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def _list(values, spec):
    return "[" + ", ".join(format(float(v), spec) for v in values) + "]"


def front_members(study, results, track, energy):
    """(design, result) pairs on the tracking-energy Pareto front across every design."""
    pairs = [(d, r) for r in results for d in DESIGNS if d in r["designs"]]
    xy = [(figure(r, d, track), figure(r, d, energy)) for d, r in pairs]
    return pairs, xy, pareto_front(xy)


def _pareto_lines(study, results, track, energy, on_test):
    pairs, _, front = front_members(study, results, track, energy)
    where = "mean over the test set" if on_test else "nominal plant"
    lines = ["## Pareto front: tracking against energy", "",
             f"Every design at every point, tracking as the mission's RMS and energy as its "
             f"total ({where}); {len(front)} of {len(pairs)} are on the front (no other is "
             "better in both).", "",
             "| design | point | RMS cm | energy kJ | J |"
             + (" lost control (of test plants) |" if on_test else ""),
             "|---|---|---|---|---|" + ("---|" if on_test else "")]
    for i in front:
        d, r = pairs[i]
        lost = (f" {_fmt(figure(r, d, 'lost'), 1, '.0f')} of "
                f"{r['test_plants'] * len(r['tasks'])} |" if on_test else "")
        lines.append(f"| {d} | {_point_text(study, r)} | {_fmt(figure(r, d, track), 100, '.2f')}"
                     f" | {_fmt(figure(r, d, energy), 1e-3, '.2f')} | "
                     f"{_fmt(figure(r, d, 'objective'), 1, '.3f')} |{lost}")
    return lines + ["", "![Pareto front](pareto.png)", ""]


def _sensitivity_lines(study, results, design):
    if not study.axes:
        return []
    sens = sensitivity(results, study.axes, design)
    order = sorted(study.axes, key=lambda a: -(sens[a.name]["effect"]
                                               if math.isfinite(sens[a.name]["effect"])
                                               else -1.0))
    lines = ["## Sensitivity of the objective to each axis", "",
             f"Summed objective J of {DESIGN_LABELS[design]}: its median over the points with "
             "each value of the axis (min–max), axes by their effect (the largest minus the "
             "smallest median).", "",
             "| axis | effect on J | value: median (min–max) |", "|---|---|---|"]
    for a in order:
        e = sens[a.name]
        cells = "; ".join(f"{_value_text(v)}: {_fmt(m)} ({_fmt(lo)}–{_fmt(hi)})"
                          for v, m, lo, hi in zip(e["values"], e["median"], e["min"],
                                                  e["max"], strict=True))
        lines.append(f"| {_axis_label(a)} | {_fmt(e['effect'])} | {cells} |")
    return lines + ["", "![Sensitivity](sensitivity.png)", ""]


def _points_lines(study, results, track, energy, limit=200):
    designs = [d for d in DESIGNS if d in study.compute]
    main = main_design(study.compute)
    lines = ["## Every point", "", f"RMS and energy as on the front; all figures in `{TABLE}`, "
             f"each point's designs and configurations in `{POINTS}/<id>.json`.", "",
             "| id | " + " | ".join(a.name for a in study.axes)
             + " | " + " | ".join(f"J {d}" for d in designs)
             + f" | RMS cm ({main}) | energy kJ ({main}) |",
             "|" + "---|" * (1 + len(study.axes) + len(designs) + 2)]
    for r in results[:limit]:
        lines.append(f"| {r['id']} | "
                     + " | ".join(_value_text(r["axes"][a.name]) for a in study.axes)
                     + " | " + " | ".join(_fmt(figure(r, d, "objective")) for d in designs)
                     + f" | {_fmt(figure(r, main, track), 100, '.2f')}"
                     + f" | {_fmt(figure(r, main, energy), 1e-3, '.2f')} |")
    if len(results) > limit:
        lines.append(f"\n… and {len(results) - limit} more in `{TABLE}`.")
    return lines + [""]


def _plots(study, results, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    track, energy = tracking_energy(study.compute)
    pairs, xy, front = front_members(study, results, track, energy)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for d in DESIGNS:
        idx = [i for i, (dd, _) in enumerate(pairs) if dd == d]
        if idx:
            ax.scatter(100 * xy[idx, 0], 1e-3 * xy[idx, 1], s=18, alpha=0.7,
                       label=DESIGN_LABELS[d])
    if front:
        ax.plot(100 * xy[front, 0], 1e-3 * xy[front, 1], "k-", lw=1, drawstyle="steps-post",
                label="Pareto front")
        ax.scatter(100 * xy[front, 0], 1e-3 * xy[front, 1], s=60, facecolors="none",
                   edgecolors="k")
    ax.set_xscale("log")
    ax.set_xlabel("mission RMS tracking error, cm" + (" (test set mean)"
                                                      if track.startswith("test") else ""))
    ax.set_ylabel("mission energy, kJ" + (" (test set mean)"
                                          if energy.startswith("test") else ""))
    ax.set_title(f"{study.name}: tracking against energy, every design and point")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "pareto.png", dpi=110)
    plt.close(fig)

    design = main_design(study.compute)
    axes = list(study.axes)
    n = max(1, len(axes))
    fig, panels = plt.subplots(1, n, figsize=(3.6 * n, 3.6), squeeze=False)
    sens = sensitivity(results, axes, design)
    for ax, a in zip(panels[0], axes, strict=False):
        e = sens[a.name]
        pos = (np.asarray(e["values"], dtype=float) if a.numeric
               else np.arange(len(e["values"])))
        for k, v in enumerate(e["values"]):
            ys = [figure(r, design, "objective") for r in results if r["axes"][a.name] == v]
            ax.scatter(np.full(len(ys), pos[k]), ys, s=10, alpha=0.4, color="C0")
        ax.plot(pos, e["median"], "o-", color="C1", label="median")
        if not a.numeric:
            ax.set_xticks(pos, [_value_text(v) for v in e["values"]], rotation=20)
        ax.set_xlabel(f"{a.name}, m" if a.kind == "thruster_shift" else _axis_label(a),
                      fontsize=9)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    panels[0][0].set_ylabel(f"summed objective J ({design})")
    panels[0][0].legend(fontsize=8)
    fig.suptitle(f"{study.name}: sensitivity of the objective to each axis", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "sensitivity.png", dpi=110)
    plt.close(fig)


def write_summary(study, out, docs, meta):
    """``summary.md``, ``pareto.png`` and ``sensitivity.png`` from the points in ``docs``."""
    out = Path(out)
    results = [docs[p.id]["result"] for p in study.points() if p.id in docs]
    write_atomic(out / "summary.md", markdown(study, results, meta))
    if results:
        _plots(study, results, out)


# -- the command ---------------------------------------------------------------------------


def study_command(argv):
    """Run a study file's points and write its results; returns the exit status."""
    p = Parser(prog="auv-reconfig study", description=__doc__.splitlines()[0])
    p.add_argument("file", help="the study file (config/studies/*.yaml)")
    p.add_argument("--output-dir", default=None,
                   help="where the results go (default: results/studies/<study name>)")
    p.add_argument("--scheduler", default=None,
                   help="address of an existing Dask scheduler, e.g. tcp://HOST:8786 "
                   "(default: a local cluster on 127.0.0.1)")
    p.add_argument("--workers", type=bounded(int, 1, 1024), default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--limit", type=bounded(int, 1, 10**6), default=None,
                   help="compute at most this many points now (the rest on the next run)")
    p.add_argument("--summary-only", action="store_true",
                   help="write the summary from the points already computed; compute none")
    p.add_argument("--no-progress", action="store_true",
                   help="a line per point instead of the progress bar")
    args = p.parse_args(argv)
    if args.scheduler and args.workers:
        raise UsageError("--workers: only for the local cluster, not with --scheduler")
    study = load_study(args.file)
    out = Path(args.output_dir or Path("results") / "studies" / study.name)
    if args.summary_only:
        if not (out / POINTS).is_dir():
            raise UsageError(f"--summary-only: no points computed in {out} yet")
        done = load_done(out, study)
        write_table(study, out, done)
        write_summary(study, out, done, {"computed": 0, "wall_s": 0.0, "workers": 0})
        print(f"wrote {out / 'summary.md'} and {out / TABLE} from {len(done)} of {study.size} "
              "points")
        return 0
    res = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                    limit=args.limit, progress=not args.no_progress,
                    log=lambda line: print(line, flush=True))
    print(f"wrote {out / 'summary.md'}, {out / TABLE} and {out / POINTS}/ "
          f"({res['done']} of {res['total']} points, {res['computed']} computed now, "
          f"{res['wall_s']:.0f} s)")
    return 1 if res["failed"] else 0


def main(argv=None):
    """Entry point of ``auv-reconfig study``."""
    return run_command("auv-reconfig study", study_command,
                       sys.argv[1:] if argv is None else argv)
