"""The bring-up's CPU meter: CPU ms per control step of each process over the loop's window.

Two real processes, one spinning and one asleep, sampled as the bring-up does;
the spinner's CPU over a window inside the samples is about the window's length,
the sleeper's about nothing, and only the loop's nodes make the total. The
interpolation at the window's ends is checked on samples given by hand.
"""

import subprocess
import sys
import time

import pytest

from auv_reconfig.app.cpu import CpuMeter


def test_cpu_per_step_over_the_window_only():
    spin = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    nap = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    meter = CpuMeter()
    try:
        children = [('simulator', spin.pid), ('optimizer', nap.pid)]
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.6:
            meter.sample(children, time.monotonic())
            time.sleep(0.1)
    finally:
        spin.kill()
        nap.kill()
        spin.wait()
        nap.wait()
    window = (t0 + 0.3, t0 + 1.3)  # 1 s of wall time, 100 "steps" of 10 ms
    cpu = meter.per_step(*window, steps=100)
    # A spinner on a shared machine gets more than a tenth of a core, never more than one.
    assert 1.0 < cpu['simulator'] <= 10.5, cpu
    assert cpu['optimizer'] < 0.5, cpu
    assert cpu['loop_total'] == cpu['simulator']  # the optimizer is not the loop's cost
    assert meter.per_step(None, None, 100) == {} and meter.per_step(*window, steps=0) == {}


def test_interpolated_at_the_window_ends():
    meter = CpuMeter()
    meter._procs[1] = ('controller', None)
    meter._samples[1] = ([0.0, 1.0, 2.0, 3.0], [5.0, 5.5, 6.5, 6.5])
    # From t = 0.5 (5.25 s CPU) to t = 2.5 (6.5 s): 1.25 s over 50 steps.
    assert meter.per_step(0.5, 2.5, 50)['controller'] == pytest.approx(25.0)
    # A process that lived in part of the window counts over that part only.
    assert meter.per_step(-5.0, 1.0, 10)['controller'] == pytest.approx(50.0)
