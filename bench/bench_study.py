"""Benchmark of design studies on Dask: points/min on one and two local workers, overhead.

Prints, measured in this one run on this machine:

* start-up of a local cluster (scheduler, nannies, workers, the kernels loaded
  once per worker) with one and with two workers;
* points/min of a bench study (the shipped small study's grid with a ``seed``
  axis of replicates, at a somewhat larger budget) on one worker and on two,
  the speed-up and its ratio to the ideal 2x;
* the per-point scheduling overhead: a no-op point's cost through the same
  client (submit, as_completed, result), as a throughput with many points in
  flight and as the latency of one point at a time; and the whole driver's
  overhead in the two-worker run, (wall - sum of point times / workers) / points;
* from these, the time of a 1,000-point study on a 100-core cluster, for the
  bench study's points and for the realistic study's (``make study``) if its
  results are there.

Ends with one machine-readable line:
``BENCH points_per_min_1=<n> points_per_min_2=<n> speedup=<x> overhead_ms=<ms>``.
The machine may be shared: compare the ratios within one run.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from auv_reconfig.app.cluster import WarmKernels, dask_client  # noqa: E402
from auv_reconfig.app.study import run_study  # noqa: E402
from auv_reconfig.core.schema import load_yaml  # noqa: E402
from auv_reconfig.core.study import load_study  # noqa: E402

SMALL = REPO / "config" / "studies" / "ci_small.yaml"
REALISTIC = REPO / "results" / "studies" / "stern_pair_current" / "points"


def _noop(i):
    return i


def _bench_study(directory, replicates, population, generations, ensemble):
    """The small study with a seed axis of ``replicates`` and the given budget."""
    import yaml

    doc = load_yaml(SMALL)
    doc["name"] = "bench_study"
    doc["mission"] = str((SMALL.parent / doc["mission"]).resolve())
    doc["budget"].update(population=population, generations=generations, ensemble=ensemble)
    doc["axes"]["seed"] = list(range(replicates))
    path = Path(directory) / "bench_study.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return load_study(path)


def _run(study, workers, directory):
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        problems = study.problems()
        client.register_plugin(WarmKernels(problems[0].vehicle, problems[0].tasks[0]))
        startup = time.perf_counter() - t0
        out = Path(directory) / f"w{workers}"
        t1 = time.perf_counter()
        res = run_study(study, out, client=client, progress=False, log=lambda _: None)
        wall = time.perf_counter() - t1
        overhead = _scheduling(client) if workers == 2 else None
    points = [json.loads(p.read_text()) for p in (out / "points").glob("*.json")]
    busy = sum(p["run"]["wall_s"] for p in points)
    cpu = sum(p["run"]["cpu_s"] for p in points)
    assert res["computed"] == len(points) == study.size, res
    return {"startup_s": startup, "wall_s": wall, "busy_s": busy,
            "per_min": 60.0 * study.size / wall, "points": {p["result"]["id"]: p["result"]
                                                             for p in points},
            "driver_overhead_s": (wall - busy / workers) / study.size, "scheduling": overhead,
            "cpu_share": cpu / busy,
            "point_s": statistics.median(p["run"]["wall_s"] for p in points)}


def _scheduling(client, many=400, one=50):
    """Seconds per no-op task with ``many`` in flight, and the latency of one at a time."""
    from distributed import as_completed

    client.submit(_noop, -1, pure=False).result()
    t0 = time.perf_counter()
    futures = [client.submit(_noop, i, pure=False) for i in range(many)]
    for f in as_completed(futures):
        f.result()
    throughput = (time.perf_counter() - t0) / many
    lat = []
    for i in range(one):
        t = time.perf_counter()
        client.submit(_noop, i, pure=False).result()
        lat.append(time.perf_counter() - t)
    return {"throughput_s": throughput, "latency_s": statistics.median(lat)}


def _projection(point_s, efficiency, overhead_s, startup_s, points=1000, cores=100):
    """Wall time of ``points`` points on ``cores`` single-threaded workers, s."""
    rounds = -(-points // cores)
    return startup_s + rounds * point_s / efficiency + points * overhead_s


def main(argv=None):
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=3,
                        help="seed-axis values of the bench study (4 points each)")
    parser.add_argument("--population", type=int, default=32)
    parser.add_argument("--generations", type=int, default=16)
    parser.add_argument("--ensemble", type=int, default=4)
    args = parser.parse_args(argv)
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        study = _bench_study(tmp, args.replicates, args.population, args.generations,
                             args.ensemble)
        print(f"bench study: {study.size} points (ci_small's grid x {args.replicates} seeds, "
              f"population {args.population}, {args.generations} generations, K = "
              f"{args.ensemble}); load average "
              f"before: {load[0]:.2f} on {os.cpu_count()} cores", flush=True)
        one = _run(study, 1, tmp)
        two = _run(study, 2, tmp)
    same = one["points"] == two["points"]
    speedup = two["per_min"] / one["per_min"]
    s = two["scheduling"]
    print(f"cluster start-up incl. kernel load: 1 worker {one['startup_s']:.1f} s, "
          f"2 workers {two['startup_s']:.1f} s")
    for label, r in (("1 worker ", one), ("2 workers", two)):
        print(f"{label}: {r['per_min']:6.2f} points/min ({r['wall_s']:.1f} s, median point "
              f"{r['point_s']:.2f} s, the points got {r['cpu_share']:.0%} of a core each)")
    print(f"speed-up {speedup:.2f}x of the ideal 2x ({speedup / 2:.0%}); results identical "
          f"on 1 and 2 workers: {same}")
    print(f"scheduling overhead per point: {1e3 * s['throughput_s']:.2f} ms with "
          f"{400} in flight, {1e3 * s['latency_s']:.2f} ms latency one at a time; whole "
          f"driver (2 workers): {1e3 * two['driver_overhead_s']:.0f} ms per point (wall - "
          "busy/workers, includes the tail where one worker idles)")
    efficiency = speedup / 2
    rows = [("bench study", two["point_s"])]
    if REALISTIC.is_dir():
        runs = [json.loads(p.read_text())["run"] for p in REALISTIC.glob("*.json")]
        if runs:
            rows.append((f"stern_pair_current ({len(runs)} points of make study, wall)",
                         statistics.median(r["wall_s"] for r in runs)))
        cpu = [r["cpu_s"] for r in runs if "cpu_s" in r]
        if cpu:
            rows.append(("stern_pair_current (its CPU time: an unloaded core)",
                         statistics.median(cpu)))
    for label, point_s in rows:
        ideal = _projection(point_s, 1.0, s["throughput_s"], two["startup_s"])
        real = _projection(point_s, efficiency, s["throughput_s"], two["startup_s"])
        print(f"1,000 points of {label} (median point {point_s:.1f} s) on 100 cores: "
              f"{ideal / 60:.1f} min at perfect scaling, {real / 60:.1f} min at this "
              f"run's 2-worker efficiency")
    load = os.getloadavg()
    print(f"load average after: {load[0]:.2f}")
    print(f"BENCH points_per_min_1={one['per_min']:.3f} points_per_min_2={two['per_min']:.3f} "
          f"speedup={speedup:.3f} overhead_ms={1e3 * s['throughput_s']:.3f}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
