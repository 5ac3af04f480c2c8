"""The loop bench works: ``bench/bench_loop.py --quick`` flies its six ways and prints figures.

Real processes over DDS (loopback, the run's domain). Asserted: a row per way with
each loop node's CPU ms per control step (or the composed loop process's), the
recorder's column zero exactly when it did not run, and a BENCH line whose
figures are positive. Not a timing test: no measured figure is compared with a
target or with another measured figure (on a shared machine the run without the
recorder can cost more than the one with it).
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.system, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent


def test_the_loop_bench_prints_cpu_per_step_of_every_way(ros_env):
    env = {**ros_env, 'AUV_RECONFIG_DOMAIN_ID': ros_env['ROS_DOMAIN_ID']}
    run = subprocess.run([sys.executable, 'bench/bench_loop.py', '--quick'], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [line.split() for line in run.stdout.splitlines()
            if line.startswith(('separate ', 'composed '))]
    assert len(rows) == 12, run.stdout  # six ways, then their medians
    bench = dict(re.findall(r'(\w+)=([\d.]+)', run.stdout.split('BENCH', 1)[1]))
    figures = {k: float(v) for k, v in bench.items()}
    keys = {'loop_cpu_ms_per_step', 'loop_cpu_ms_per_step_no_record',
            'loop_cpu_ms_per_step_rtf5', 'loop_rtf', 'loop_rtf_at_5'}
    assert set(figures) == keys | {f'{k}_separate' for k in keys}
    assert all(v > 0.0 for v in figures.values()), figures
    assert figures['loop_rtf_at_5'] <= 5.5 and figures['loop_rtf_at_5_separate'] <= 5.5
    for row in rows:  # the way, steps, rtf, six processes, the total, 'load', the load
        nodes, total = [float(v) for v in row[-9:-3]], float(row[-3])
        # Each printed figure is rounded to 0.01: the sum of seven roundings may be off by
        # half a unit each.
        assert total == pytest.approx(sum(nodes), abs=0.005 * (len(nodes) + 1) + 1e-9), row
        composed = row[0] == 'composed'
        # simulator .. supervisor in their own processes, or all four in the loop process
        assert all((v > 0.0) != composed for v in nodes[:4]), row
        assert (nodes[5] > 0.0) == composed, row
        assert (nodes[4] > 0.0) == (row[3] == 'rec'), row  # the recorder


def test_the_transport_bench_prints_the_cost_of_a_message_and_the_loop_floor(ros_env):
    run = subprocess.run([sys.executable, 'bench/bench_transport.py', '--runs', '1',
                          '--round-trips', '200'], cwd=REPO, env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [line for line in run.stdout.splitlines() if 'µs CPU per message' in line]
    assert len(rows) == 3, run.stdout  # Bool, Odometry, Bool with a second reader
    bench = dict(re.findall(r'(\w+)=([\d.]+)', run.stdout.split('BENCH', 1)[1]))
    f = {k: float(v) for k, v in bench.items()}
    assert set(f) == {'transport_us_per_message', 'transport_us_per_message_odom',
                      'transport_us_per_message_two_readers', 'loop_floor_ms_per_step',
                      'loop_floor_ms_per_step_recorded'}
    assert all(v > 0.0 for k, v in f.items() if k.startswith('transport')), f
    # The floor is the stated arithmetic of the printed figures (9 messages, 12 or 21 takes).
    take = f['transport_us_per_message_two_readers'] - f['transport_us_per_message']
    publish = f['transport_us_per_message'] - take
    assert f['loop_floor_ms_per_step'] == pytest.approx((9 * publish + 12 * take) / 1000,
                                                        abs=0.02)
    assert f['loop_floor_ms_per_step_recorded'] == pytest.approx(
        (9 * publish + 21 * take) / 1000, abs=0.02)


def test_the_transport_bench_refuses_a_run_too_short_to_measure():
    run = subprocess.run([sys.executable, 'bench/bench_transport.py', '--round-trips', '10'],
                         cwd=REPO, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert '--round-trips must be >= 100' in run.stderr and 'Traceback' not in run.stderr
