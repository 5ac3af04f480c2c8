"""The loop bench works: ``bench/bench_loop.py --quick`` flies its three ways and prints figures.

Real processes over DDS (loopback, the run's domain). Asserted: a row per way with
each loop node's CPU ms per control step, and a BENCH line whose totals are the
rows' (recorder on costs more than off) and whose real-time factors are positive.
Not a timing test: no figure is compared with a target.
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
    rows = [line.split() for line in run.stdout.splitlines() if line.startswith('rtf ')]
    assert len(rows) == 6, run.stdout  # three ways, then their medians
    bench = dict(re.findall(r'(\w+)=([\d.]+)', run.stdout.split('BENCH', 1)[1]))
    figures = {k: float(v) for k, v in bench.items()}
    assert set(figures) == {'loop_cpu_ms_per_step', 'loop_cpu_ms_per_step_no_record',
                            'loop_cpu_ms_per_step_rtf5', 'loop_rtf', 'loop_rtf_at_5'}
    assert 0.0 < figures['loop_cpu_ms_per_step_no_record'] < figures['loop_cpu_ms_per_step']
    assert figures['loop_rtf'] > 0.0 and 0.0 < figures['loop_rtf_at_5'] <= 5.5
    for row in rows:  # the way, steps, rtf, five nodes, the total, 'load', the load
        nodes, total = [float(v) for v in row[-8:-3]], float(row[-3])
        assert total == pytest.approx(sum(nodes), abs=0.02), row
        assert all(v > 0.0 for v in nodes[:4]), row  # simulator .. supervisor
