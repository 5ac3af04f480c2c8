"""The objective of a configuration on a task: what a rollout's lanes score.

Seed paper, Section 4.

Every lane (one candidate on one truth plant) gets two normalised objectives

    f_track  = rms / RMS_SCALE + penalty           RMS_SCALE  = 0.1 m
    f_energy = energy / (T · POWER_SCALE) + penalty   POWER_SCALE = 100 W

i.e. tracking in units of a 10 cm inspection tolerance and energy as a mean
power in units of 100 W (about a quarter of the RSM's full-thrust draw). The
penalty is SATURATION_WEIGHT × (fraction of saturated steps) and, for a lane
that diverged or produced NaN, DIVERGENCE_PENALTY × (1 + fraction of the task
not completed), so no candidate ever crashes a run. A lane's objective is
J_k = w_track f_track + w_energy f_energy; a candidate's is the ensemble
aggregate (``settings.OptimizerSettings``: mean + β·worst, or CVaR).
"""

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .rollout import BatchResult
from .settings import LOST_RMS, OptimizerSettings

RMS_SCALE = 0.1  # m
POWER_SCALE = 100.0  # W
SATURATION_WEIGHT = 2.0
DIVERGENCE_PENALTY = 1.0e3
# A candidate whose RMS error already exceeds this many times the best one's (or the
# RMS scale) is stopped early: it cannot be chosen, and it costs most when it is bad.
TRUNCATE_FACTOR = 10.0
# Lost control (a lane): diverged, or worse than the inspection tolerance, or saturated
# most of the time, or rolled / pitched beyond what an inspection AUV may.
LOST_SATURATION = 0.5
LOST_ATTITUDE = math.radians(30.0)


@dataclass(frozen=True)
class Fitness:
    """Score of one configuration on one task (one plant, or an ensemble's aggregate)."""

    ise: float  # m^2 s
    rms: float  # m
    energy: float  # J
    saturation: float  # fraction of steps
    objective: float  # weighted J
    diverged: bool
    f_track: float = 0.0
    f_energy: float = 0.0
    rms_origin: float = 0.0  # m, error of the body origin against the desired pose
    rms_bow: float = 0.0  # m, ... of the bow point
    lost: bool = False  # lost control (see LOST_*)


@dataclass(frozen=True)
class EnsembleFitness:
    """Score of one configuration over the K truth plants of an ensemble."""

    members: int
    objective: float  # the aggregate J the search minimises
    mean_rms: float  # m
    worst_rms: float  # m
    mean_energy: float  # J
    worst_energy: float  # J
    mean_rms_bow: float  # m
    worst_rms_bow: float  # m
    worst_saturation: float
    lost: int  # members on which control was lost


def lane_objectives(r: BatchResult, steps: int, settings: OptimizerSettings
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(f_track, f_energy, J, lost, energy) per lane (L,) of a BatchResult (module docstring).

    ``steps`` is the task's control steps; ``energy`` (J) is extrapolated to the whole
    task for a lane stopped at the ISE limit.
    """
    # Every BatchResult has them (Rollout fills them in; scoring's chunks keep them).
    assert r.max_roll is not None and r.max_pitch is not None
    energy = np.where(r.truncated, r.energy * steps / np.maximum(r.steps_done, 1), r.energy)
    incomplete = 1.0 - r.steps_done / steps
    bad = r.diverged | ~np.isfinite(r.ise) | ~np.isfinite(energy)
    penalty = SATURATION_WEIGHT * r.saturation + np.where(
        bad, DIVERGENCE_PENALTY * (1.0 + incomplete), 0.0)
    with np.errstate(invalid="ignore"):
        f_track = np.where(bad, 0.0, r.rms / RMS_SCALE) + penalty
        f_energy = np.where(bad, 0.0, energy / (r.duration * POWER_SCALE)) + penalty
    total = settings.w_track * f_track + settings.w_energy * f_energy
    with np.errstate(invalid="ignore"):
        lost = (bad | ~(r.rms <= LOST_RMS) | (r.saturation > LOST_SATURATION)
                | (r.max_roll > LOST_ATTITUDE) | (r.max_pitch > LOST_ATTITUDE))
    return f_track, f_energy, total, lost, energy


def aggregate(values: ArrayLike, settings: OptimizerSettings) -> np.ndarray:
    """A candidate's aggregate of its members' values (P, K) -> (P,)."""
    v = np.asarray(values, dtype=float)
    if v.shape[1] == 1:
        return v[:, 0]
    if settings.aggregate == "cvar":
        tail = max(1, math.ceil(settings.beta * v.shape[1]))
        return np.sort(v, axis=1)[:, -tail:].mean(axis=1)
    return v.mean(axis=1) + settings.beta * v.max(axis=1)
