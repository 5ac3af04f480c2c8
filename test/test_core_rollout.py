"""Fast-tier tests of the closed-loop rollout on the tidal-turbine mission.

What is tested and why
----------------------
* Tracking: every default task of ``config/missions/tidal_turbine.yaml``, flown
  by the fully actuated BlueROV2 Heavy in its stock ``heavy`` configuration,
  is tracked without divergence with RMS error below 0.1 m, with the shipped
  ocean currents (given to the controller as its estimate) and without them.
  With an exact model and thrust in reserve the error would obey
  ë + K_d ė + K_p e = 0 and stay at zero; what remains comes from the 0.1 s
  thrust lag and the 20 Hz zero-order hold, so a wrong sign or term anywhere in
  plant, control law or allocation shows up as metres, not centimetres.
* The compiled rollout (``kernels.rollout_batch``) and the plain numpy loop
  (``rollout.reference_rollout``) agree on ISE, energy and final state, on
  saturating and non-saturating runs of both vehicles.
* Batch semantics: a candidate's result does not depend on its neighbours in
  the batch or on the parallel/serial kernel (a data race would show here), the
  run is deterministic, and the metrics equal those recomputed from the trace.
* ``initial_state`` puts the tracking point on the reference at t = 0.

No ROS is imported.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from auv_reconfig.core import control, rollout
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.thrusters import control_matrix

REPO_ROOT = Path(__file__).resolve().parent.parent
MISSION = REPO_ROOT / "config" / "missions" / "tidal_turbine.yaml"
HEAVY = REPO_ROOT / "config" / "vehicles" / "bluerov2_heavy.yaml"
TASK_NAMES = ("transit", "survey", "hub_hover")
TRACKING_RMS = 0.1  # m, about twice the worst measured (0.053 m, survey in current)
AGREEMENT = 1e-8  # relative: compiled vs numpy loop, measured ~1e-11


@pytest.fixture(scope="module")
def heavy_mission():
    """The tidal-turbine mission flown by the BlueROV2 Heavy."""
    return load_mission(MISSION, vehicle_path=HEAVY)


@pytest.fixture(scope="module")
def rsm_mission():
    """The tidal-turbine mission with its own vehicle (the RSM)."""
    return load_mission(MISSION)


def _short(task, steps):
    """``task`` cut to its first ``steps`` control steps (same reference, same current)."""
    return replace(task, duration=steps * task.dt)


@pytest.mark.parametrize("current", [True, False], ids=["shipped_current", "still_water"])
@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_heavy_tracks_each_default_task(heavy_mission, task_name, current):
    """Stock Heavy: no divergence, RMS < 0.1 m, peak position error < 0.3 m, ends on the goal.

    With the shipped current (which the controller is given as its estimate) and
    with the current removed; measured RMS 0.035 / 0.053 / 0.036 m and
    0.051 / 0.037 / 0.018 m. Without the current estimate the same runs give
    1.4-2.9 m, so the bound also guards the current compensation.
    """
    vehicle = heavy_mission.vehicle
    config = vehicle.configuration("heavy")
    task = heavy_mission.task(task_name)
    if not current:
        task = replace(task, current=(0.0, 0.0, 0.0))
    result = rollout.Rollout(vehicle, task).run([config])
    assert not result.diverged[0]
    assert result.steps_done[0] == task.steps
    assert result.rms[0] < TRACKING_RMS
    trace = rollout.simulate(vehicle, task, config)
    assert trace.result.ise[0] == pytest.approx(result.ise[0], rel=1e-12)
    assert np.linalg.norm(trace.error[:, :3], axis=1).max() < 0.3
    # The run ends on the task's end pose: transit and station keeping end after a
    # settling hold; a survey ends the instant its reference stops (measured 0.13 m).
    pose, _ = control.tracking_point_pose(trace.eta[-1], trace.nu[-1], config.tracking_point)
    gap = np.linalg.norm(pose[:3] - task.end_pose()[:3])
    assert gap < (0.25 if task.kind == "survey" else 0.1)


def _saturating(config):
    """``config`` with stiff gains and an off-centre tracking point, so thrust saturates."""
    return replace(config, name="stiff", kp=np.full(6, 3.0), kd=np.full(6, 3.0),
                   tracking_point=np.array([0.1, -0.05, 0.05]))


def _agreement_cases(heavy_mission, rsm_mission):
    heavy, rsm = heavy_mission.vehicle, rsm_mission.vehicle
    stiff = _saturating(heavy.configuration("heavy"))
    offset = np.r_[1.0, -0.5, 0.3, 0.0, 0.0, 0.4, np.zeros(6)]
    x0 = rollout.initial_state(heavy_mission.task("transit"), stiff.tracking_point) + offset
    return {
        "heavy_transit": (heavy, heavy_mission.task("transit"), heavy.configuration("heavy"),
                          None),
        "heavy_stiff_offset": (heavy, heavy_mission.task("transit"), stiff, x0),
        "rsm_vectored_survey": (rsm, rsm_mission.task("survey"),
                                rsm.configuration("vectored_hand"), None),
        "rsm_fixed_hover": (rsm, rsm_mission.task("hub_hover"), rsm.configuration("rsm_fixed"),
                            None),
    }


@pytest.mark.parametrize("case", ["heavy_transit", "heavy_stiff_offset", "rsm_vectored_survey",
                                  "rsm_fixed_hover"])
def test_compiled_rollout_matches_numpy_reference(heavy_mission, rsm_mission, case):
    """100 steps: ISE, energy and final state (η, ν, T) agree within 1e-8 relative."""
    vehicle, task, config, x0 = _agreement_cases(heavy_mission, rsm_mission)[case]
    steps = 100
    ise, energy, final = rollout.reference_rollout(vehicle, task, config, x0=x0, steps=steps)
    # Two copies of the candidate: with one, Rollout.run hands the kernel a read-only
    # x0 (np.broadcast_to) and numba compiles the whole rollout a second time (~50 s).
    trace = rollout.Rollout(vehicle, _short(task, steps)).run([config, config], x0=x0,
                                                               log_index=0)
    result = trace.result
    assert result.steps_done[0] == steps
    assert result.ise[0] == pytest.approx(ise, rel=AGREEMENT)
    assert result.energy[0] == pytest.approx(energy, rel=AGREEMENT)
    assert_allclose(result.final[0], final, rtol=0, atol=AGREEMENT * np.abs(final).max())
    if case == "heavy_stiff_offset":
        # This case exists to run the active-set branch of the allocator in both loops.
        assert trace.saturated.sum() >= 5


def test_batch_results_do_not_depend_on_batch_neighbours_or_threads(heavy_mission):
    """Each candidate of a parallel batch equals its serial, single-candidate run."""
    vehicle = heavy_mission.vehicle
    task = _short(heavy_mission.task("survey"), 200)
    base = vehicle.configuration("heavy")
    rng = np.random.default_rng(200)
    configs = [base, _saturating(base)] + [
        replace(base, name=f"c{i}", kp=rng.uniform(0.2, 2.0, 6), kd=rng.uniform(0.5, 3.0, 6),
                tracking_point=rng.uniform(-0.1, 0.1, 3)) for i in range(6)]
    batch = rollout.Rollout(vehicle, task, parallel=True).run(configs)
    again = rollout.Rollout(vehicle, task, parallel=True).run(configs)
    assert_allclose(again.ise, batch.ise, rtol=0, atol=0)  # deterministic
    # Same arithmetic, so agreement is to round-off at most; a race between
    # candidates' scratch would change results at O(1).
    for i, config in enumerate(configs):
        alone = rollout.Rollout(vehicle, task, parallel=False).run([config])
        assert alone.ise[0] == pytest.approx(batch.ise[i], rel=1e-12)
        assert alone.energy[0] == pytest.approx(batch.energy[i], rel=1e-12)
        assert_allclose(alone.final[0], batch.final[i], rtol=1e-12, atol=1e-12)


def test_metrics_equal_those_recomputed_from_the_trace(heavy_mission):
    """ISE = Σ(‖e_p‖² + (ℓ e_ψ)²) dt, RMS = √(ISE / T), energy = Σ P(T) dt, saturation share."""
    vehicle = heavy_mission.vehicle
    task = heavy_mission.task("hub_hover")
    trace = rollout.simulate(vehicle, task, _saturating(vehicle.configuration("heavy")))
    r = trace.result
    e = trace.error
    ise = np.sum(np.sum(e[:, :3] ** 2, axis=1) + (rollout.HEADING_SCALE * e[:, 5]) ** 2) * task.dt
    assert r.ise[0] == pytest.approx(ise, rel=1e-12)
    assert r.rms[0] == pytest.approx(np.sqrt(ise / (task.steps * task.dt)), rel=1e-12)
    power = vehicle.thrusters.power(trace.thrust, vehicle.rho).sum(axis=1)
    assert r.energy[0] == pytest.approx(power.sum() * task.dt, rel=1e-9)
    assert r.saturation[0] == pytest.approx(trace.saturated.mean(), abs=1e-12)
    # The logged wrench is the one the commands make.
    cfg = _saturating(vehicle.configuration("heavy"))
    b = control_matrix(vehicle.thrusters.positions, cfg.azimuth, cfg.elevation)
    assert_allclose(trace.tau, trace.command @ b.T, atol=1e-9)


@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_initial_state_puts_the_tracking_point_on_the_reference(heavy_mission, task_name):
    """Pose and rate of r_p at t = 0 equal η_d(0) and η̇_d(0), for one r_p and a stack."""
    task = heavy_mission.task(task_name)
    pos, vel, _ = task.reference(np.zeros(1))
    points = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [-0.4, 0.1, -0.2]])
    stacked = rollout.initial_state(task, points)
    assert stacked.shape == (3, 12)
    for r_p, x0 in zip(points, stacked, strict=True):
        assert_allclose(rollout.initial_state(task, r_p), x0, atol=1e-14)
        pose, rate = control.tracking_point_pose(x0[:6], x0[6:], r_p)
        assert_allclose(pose, pos[0], atol=1e-12)
        assert_allclose(rate, vel[0], atol=1e-12)


class _MovingStart:
    """A task stand-in whose reference starts in motion (the mission's all start at rest)."""

    start_time = 0.0

    def __init__(self, pos, vel):
        self.pos, self.vel = np.asarray(pos, float), np.asarray(vel, float)

    def reference(self, t):
        """Pose, rate and (unused) acceleration at times ``t``."""
        k = len(t)
        return np.tile(self.pos, (k, 1)), np.tile(self.vel, (k, 1)), np.zeros((k, 6))


def test_initial_state_matches_a_moving_reference():
    """With turning and moving references the ω × r_p terms of initial_state matter."""
    rng = np.random.default_rng(210)
    for _ in range(10):
        pos = np.r_[rng.uniform(-5, 5, 3), rng.uniform(-0.5, 0.5, 2), rng.uniform(-3, 3)]
        task = _MovingStart(pos, rng.uniform(-0.5, 0.5, 6))
        points = rng.uniform(-0.4, 0.4, (4, 3))
        for r_p, x0 in zip(points, rollout.initial_state(task, points), strict=True):
            pose, rate = control.tracking_point_pose(x0[:6], x0[6:], r_p)
            assert_allclose(pose, task.pos, atol=1e-12)
            assert_allclose(rate, task.vel, atol=1e-12)
