"""GA budget and objective weights, shared by mission files, the CLI, nodes and the optimizer.

Kept apart from ``optimizer`` so that reading a mission does not import the GA.
``BUDGET_LIMITS`` is the one table of what a budget may be; the mission loader,
the command line and the Reconfigure service all check against it.
"""

from dataclasses import dataclass

import numpy as np

from . import defaults

ALGORITHMS = ("ga", "nsga2")
AGGREGATES = ("mean_worst", "cvar")
SAMPLING = ("lhs", "uniform", "corners", "mixed")
VALIDATION = ("corners", "none")
# The settings that take one of a few words, and those words.
CHOICES = {"algorithm": ALGORITHMS, "aggregate": AGGREGATES, "sampling": SAMPLING,
           "validate": VALIDATION}


def check_choice(name: str, value: object) -> str | None:
    """Why ``value`` is not one of setting ``name``'s words (one line), or None."""
    words = CHOICES[name]
    return None if value in words else f"{name}: must be one of {', '.join(words)}, got {value!r}"

# A task flown with a larger tracking RMS than this lost control (the study's rule, and a
# mission task's default tolerance), m: ten times a 1 cm inspection accuracy.
LOST_RMS = 0.1

# field: (type, lowest, highest)
BUDGET_LIMITS = {
    "population": (int, 4, 10000),
    "generations": (int, 1, 100000),
    "deadline": (float, 0.0, 86400.0),
    "seed": (int, 0, 2**32 - 1),
    "ensemble": (int, 1, 64),
    "beta": (float, 0.0, 100.0),
}


def check_budget(name: str, value: object) -> str | None:
    """Why ``value`` is not a valid budget field ``name`` (one line), or None."""
    kind, lo, hi = BUDGET_LIMITS[name]
    if isinstance(value, bool):
        return f"{name}: must be a{'n integer' if kind is int else ' number'}, got {value!r}"
    if kind is int and not isinstance(value, (int, np.integer)):
        return f"{name}: must be an integer in [{lo}, {hi}], got {value!r}"
    if not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
        return f"{name}: must be a number in [{lo}, {hi}], got {value!r}"
    if not lo <= value <= hi:
        return f"{name}: must be in [{lo}, {hi}], got {value!r}"
    return None


@dataclass(frozen=True)
class OptimizerSettings:
    """GA budget, objective weights and robust-scoring settings.

    ``ensemble`` is the number K of truth plants every candidate is flown on
    (K = 1: the nominal model only, exact sensors). With ``aggregate``
    "mean_worst" a candidate's objective is J = mean_k J_k + β·max_k J_k; with
    "cvar" it is the mean of its worst ⌈β K⌉ members (β the tail fraction, 0 < β ≤ 1).
    ``sampling`` is how the K plants are drawn (``uncertainty.SAMPLING``).
    ``validate`` "corners": with K > 1 the ``elite`` best distinct candidates
    the search found are scored again on its K plants plus every corner of the
    uncertainty block, and the answer is the best of them on that wider set
    (the search samples the block; the answer must hold on all of it).
    ``adversarial``: at the fraction ``augment_at`` of the generations, this
    many corners on which the best candidate does worst join the ensemble (0:
    none); the earlier phase's elite is judged with the later one's at the end.
    Raises ValueError naming the field on a bad value.
    """

    population: int = defaults.POPULATION
    generations: int = defaults.GENERATIONS
    deadline: float = 0.0  # s of wall clock; 0 = none (the search runs to its generations)
    seed: int = 0
    algorithm: str = "ga"
    w_track: float = 1.0
    w_energy: float = 0.5
    ensemble: int = 1
    beta: float = 1.0
    aggregate: str = "mean_worst"
    sampling: str = "lhs"
    validate: str = "corners"
    elite: int = 16
    adversarial: int = 4
    augment_at: float = 0.67

    def __post_init__(self) -> None:
        for name in BUDGET_LIMITS:
            why = check_budget(name, getattr(self, name))
            if why:
                raise ValueError(why)
        for name in CHOICES:
            why = check_choice(name, getattr(self, name))
            if why:
                raise ValueError(why)
        if self.aggregate == "cvar" and not 0.0 < self.beta <= 1.0:
            raise ValueError(f"beta: with aggregate cvar it is the tail fraction, in (0, 1], "
                             f"got {self.beta!r}")
        if not (_num(self.augment_at) and 0.0 < self.augment_at < 1.0):
            raise ValueError(f"augment_at: must be a fraction in (0, 1), got {self.augment_at!r}")
        for name, hi in (("elite", 1000), ("adversarial", 64)):
            v = getattr(self, name)
            lo = 1 if name == "elite" else 0
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}: must be an integer in [{lo}, {hi}], got {v!r}")
        for name in ("w_track", "w_energy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not _num(v) or v < 0:
                raise ValueError(f"{name}: must be a number >= 0, got {v!r}")
        if self.w_track + self.w_energy <= 0:
            raise ValueError("w_track, w_energy: at least one weight must be > 0")


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
