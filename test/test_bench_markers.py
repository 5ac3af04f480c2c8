"""The markers bench's interleaved report on given segments (fast tier, no mission flown).

``bench/bench_markers.py --interleave`` flies the mission with the markers switched
on and off every so many seconds and compares the CPU per step of the two; here its
report is fed segments by hand: adjacent on/off pairs give the figures (the ratio of
their CPU per step), and a run too short for one on/off pair is one line, not a
ZeroDivisionError.
"""

import importlib.util
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture()
def bench():
    spec = importlib.util.spec_from_file_location('bench_markers',
                                                  REPO / 'bench' / 'bench_markers.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _segment(on, cpu):
    return {'on': on, 'wall': 2.0, 'sim': 10.0, 'cpu': {'simulator': cpu, 'supervisor': cpu}}


def test_adjacent_on_off_pairs_give_the_ratio(bench, capsys):
    segments = [_segment(True, 0.6), _segment(False, 0.5)] * 3
    bench.interleave = lambda segment, rate, out: (segments, '', (0.5, 0.6))
    args = types.SimpleNamespace(interleave=20.0, rate=2.0, keep=None)
    assert bench.report_interleaved(args, 0.01) == 0
    out = capsys.readouterr().out
    # 1.2 s of CPU per 500 steps on, 1.0 s off: 2.4 and 2.0 ms per step.
    assert 'interleaved_on_ms=2.4000 interleaved_off_ms=2.0000 ratio=1.2000' in out
    assert 'pair_median=1.2000' in out


def test_a_run_too_short_for_one_pair_says_so(bench):
    bench.interleave = lambda segment, rate, out: ([_segment(True, 0.6)], '', (0.5, 0.6))
    args = types.SimpleNamespace(interleave=600.0, rate=2.0, keep=None)
    with pytest.raises(SystemExit, match='give --interleave a shorter time'):
        bench.report_interleaved(args, 0.01)
