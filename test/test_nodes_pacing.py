"""The simulator's pace (``nodes.simulator.pacing``), on a clock the test moves.

Fast tier, no ROS: a loop whose steps take half their paced wall time sleeps at
every step without a window and about once per window with one, keeps the real-
time factor as an average either way, never runs more than the window ahead, and
a loop far behind starts counting again instead of sprinting.
"""

import pytest

from auv_reconfig.nodes.simulator import CATCH_UP, pacing

DT = 0.02  # sim s per step
RTF = 5.0  # so a step is due every 4 ms of wall time
WORK = 0.002  # wall s a step takes


def fly(window, steps=500):
    """(sleeps, wall s at the end, the most wall s any step went ahead of its due time)."""
    now, anchor, sleeps, ahead = 0.0, None, 0, 0.0
    for k in range(steps):
        sim_time = k * DT
        wait, anchor = pacing(anchor, now, sim_time, RTF, window)
        if wait > 0.0:
            sleeps += 1
            now += wait
        ahead = max(ahead, anchor[0] + (sim_time - anchor[1]) / RTF - now)
        now += WORK
    return sleeps, now, ahead


def test_without_a_window_every_step_sleeps_to_its_due_time():
    sleeps, wall, ahead = fly(0.0)
    assert sleeps == 499  # all but the first, which starts the count
    assert wall == pytest.approx(499 * DT / RTF + WORK)
    assert ahead <= 1e-12


@pytest.mark.parametrize('window', [0.01, 0.02, 0.05])
def test_a_window_lets_steps_go_in_bursts_at_the_same_average_pace(window):
    sleeps, wall, ahead = fly(window)
    steps_per_burst = window / (DT / RTF - WORK) + 1  # 2 ms gained per step
    assert sleeps == pytest.approx(500 / steps_per_burst, rel=0.15)
    assert abs(wall - 500 * DT / RTF) <= window + WORK  # the factor, as an average
    assert ahead <= window + DT / RTF


def test_a_loop_far_behind_starts_counting_again():
    wait, anchor = pacing((0.0, 0.0), CATCH_UP + 1.0, DT, RTF, 0.02)
    assert wait == 0.0 and anchor == (CATCH_UP + 1.0, DT)
    wait, anchor = pacing((0.0, 0.0), 1.0, DT, RTF, 0.02)  # behind, but less: catches up
    assert wait == 0.0 and anchor == (0.0, 0.0)
