"""``auv-reconfig plan``: the mission plan, computed before departure (``core.plan``).

``auv-reconfig plan`` computes, for the mission's every task, the robust
configuration at the plan budget (the study's: population, generations, K and
restarts of ``auv-reconfig results``) and, for every task and thruster, the
contingencies for that thruster dead and stuck at the planned angles, with
their figures on the held-out test set at the flying rate. The searches are
jobs on Dask — a local cluster on 127.0.0.1 by default (``--workers``), an
existing one with ``--scheduler`` — in two stages (the contingencies start
from the planned configurations). The plan goes to the mission's plan file
(``plan.file`` in the mission, else ``<mission>.plan.yaml`` beside it), with
the fingerprints of the mission, vehicle and budget it was computed for.

A plan that is up to date is reused (nothing computed); one computed for
other inputs is computed again, saying which input changed. ``--check`` only
says whether the plan is up to date (exit 0) or not (exit 2, the reason in
one line). The same inputs give the same plan bit for bit, on any number of
workers.
"""

import sys
import time
from pathlib import Path

from auv_reconfig.app.common import DEFAULT_MISSION, Parser, UsageError, bounded, run_command
from auv_reconfig.core import defaults
from auv_reconfig.core.schema import ConfigError

DEFAULT_FLIGHT_RATE = defaults.CONTROL_RATE_HZ  # Hz, what the bring-up flies at


def run_plan_jobs(client, problems, bar):
    """Run PlanProblems on the Dask ``client``; their results in order."""
    from distributed import as_completed

    futures = [client.submit(_solve_on_worker, p, pure=False) for p in problems]
    order = {f.key: i for i, f in enumerate(futures)}
    out = [None] * len(futures)
    for future in as_completed(futures):
        result = future.result()
        out[order[future.key]] = result
        bar.update(1)
        bar.set_postfix(search=result["job"][-28:])
    return out


def _solve_on_worker(problem):
    import numba

    from auv_reconfig.core.plan import solve

    numba.set_num_threads(1)  # thread-local in numba: set where the job runs
    return solve(problem)


def compute(mission, flight_rate, scheduler=None, workers=None, progress=True, log=print):
    """The mission's plan, computed on Dask; returns (Plan, wall s)."""
    from tqdm import tqdm

    from auv_reconfig.app.cluster import WarmKernels, dask_client
    from auv_reconfig.core.plan import compute_plan, contingency_jobs, planned_jobs

    budget = mission.plan_budget
    total = len(planned_jobs(mission, budget)) + len(contingency_jobs(mission, budget))
    log(f"plan {mission.name}: {total} searches ({len(mission.tasks)} tasks x "
        f"{budget.restarts} restarts, then {total - len(mission.tasks) * budget.restarts} "
        f"contingencies) at population "
        f"{budget.population}, {budget.generations} generations, K = {budget.ensemble}, "
        f"{mission.search_rate_hz:g} Hz; test set at {flight_rate:g} Hz")
    t0 = time.perf_counter()
    with dask_client(scheduler, workers) as client:
        client.register_plugin(WarmKernels(mission.vehicle, mission.tasks[0]))
        bar = tqdm(total=total, unit="search", desc=f"plan {mission.name}", file=sys.stderr,
                   disable=not progress, dynamic_ncols=True)
        try:
            plan = compute_plan(mission, budget, flight_rate,
                                run_jobs=lambda problems: run_plan_jobs(client, problems, bar))
        finally:
            bar.close()
    return plan, time.perf_counter() - t0


def summary(plan):
    """The plan as a table: every entry's nominal and test-set figures."""
    from auv_reconfig.core.plan import summary_rows

    head = (f"{'task':<12} {'entry':<26} {'nominal cm':>10} {'test worst cm':>13} "
            f"{'lost':>6} {'energy kJ':>9}")
    lines = [head, "-" * len(head)]
    for task, label, e in summary_rows(plan):
        t = e.test
        lines.append(f"{task:<12} {label:<26} {100 * t['nominal_rms']:10.2f} "
                     f"{100 * t['test_worst_rms']:13.2f} {t['lost']:>3}/{t['test_plants']:<3}"
                     f"{1e-3 * t['nominal_energy']:9.2f}")
    return "\n".join(lines)


def plan_command(argv):
    """Compute (or check) the mission's plan; returns the exit status."""
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.plan import check_plan, default_plan_path, read_plan, write_plan

    p = Parser(prog="auv-reconfig plan", description=__doc__.splitlines()[0])
    p.add_argument("--mission", default=DEFAULT_MISSION, help="mission YAML (default "
                   f"{DEFAULT_MISSION})")
    p.add_argument("--output", default=None, help="the plan file (default: the mission's)")
    p.add_argument("--control-rate", type=bounded(float, 1.0, 1000.0),
                   default=DEFAULT_FLIGHT_RATE, help="the rate the mission flies at, Hz, "
                   f"for the test-set figures (default {DEFAULT_FLIGHT_RATE:g}, as "
                   "auv-reconfig mission)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask "
                   "scheduler (default: a local cluster on 127.0.0.1)")
    p.add_argument("--workers", type=bounded(int, 1, 1024), default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--force", action="store_true", help="compute it even when up to date")
    p.add_argument("--check", action="store_true", help="only say whether it is up to date")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.scheduler and args.workers:
        raise UsageError("--workers: only for the local cluster, not with --scheduler")
    mission = load_mission(args.mission)
    out = Path(args.output) if args.output else default_plan_path(mission)
    why = "no plan yet"
    if out.exists():
        try:
            old = read_plan(out, mission.vehicle)
            why = check_plan(old, mission, mission.plan_budget)
            if why is None and old.flight_rate_hz != args.control_rate and not args.check:
                why = (f"its test-set figures are at {old.flight_rate_hz:g} Hz, not "
                       f"{args.control_rate:g} Hz")
        except ConfigError as exc:
            why = f"unreadable ({str(exc).removeprefix(f'{out}: ')})"
    if args.check:
        if why is None:
            print(f"{out}: up to date for mission {mission.name} ({mission.source})")
            return 0
        raise UsageError(f"{out}: {why}")
    if why is None and not args.force:
        print(f"{out}: up to date (mission, vehicle and budget unchanged); nothing computed "
              "(--force computes it again)")
        return 0
    if why != "no plan yet" and why is not None:
        print(f"{out}: {why}; computing it again", flush=True)
    plan, wall = compute(mission, args.control_rate, args.scheduler, args.workers,
                         progress=not args.no_progress, log=lambda s: print(s, flush=True))
    write_plan(plan, out)
    print(summary(plan))
    print(f"wrote {out} ({len(plan.tasks)} tasks, {len(plan.contingencies)} contingencies) in "
          f"{wall:.0f} s")
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig plan``."""
    return run_command("auv-reconfig plan", plan_command, sys.argv[1:] if argv is None else argv)
