"""The genetic algorithm's glue to pymoo: search space, set-up, sampling, elitism.

``SearchSpace`` maps full genomes to the free (searched) genes; ``algorithm``
sets up pymoo's real-coded GA (tournament selection, SBX crossover, polynomial
mutation, elitist survival) or NSGA-II from given genes; ``problem`` is the box
it searches; ``latin_hypercube`` spreads a first population over it and
``elite`` picks the best distinct rows. Duplicates are rows equal bit for bit
(``ExactDuplicates``).
"""

import numpy as np
from numpy.typing import ArrayLike
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.core.algorithm import Algorithm
from pymoo.core.duplicate import DuplicateElimination
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from scipy.stats import qmc

from .configuration import SearchBounds
from .faults import ThrusterHealth
from .settings import OptimizerSettings


class SearchSpace:
    """Map between full genomes and the free (searched) genes."""

    def __init__(self, bounds: SearchBounds, start: ArrayLike, n: int,
                 health: ThrusterHealth | None = None):
        lower, upper = bounds.lower.copy(), bounds.upper.copy()
        template = np.clip(start, lower, upper)
        if health is not None:
            # A stuck thruster's angles are what they are; a dead one's do not matter.
            held = health.stuck | ~health.available
            az, el = health.angles(template[:n], template[n:2 * n])
            for offset, values in ((0, az), (n, el)):
                idx = offset + np.flatnonzero(held)
                template[idx] = values[held]
                lower[idx] = upper[idx] = values[held]
        self.free = upper > lower
        self.lower = lower
        self.upper = upper
        self.template = template

    def full(self, z: np.ndarray) -> np.ndarray:
        """Full genomes (P, D) of free-gene rows ``z`` (P, F), the held genes filled in."""
        x = np.repeat(self.template[None], z.shape[0], axis=0)
        x[:, self.free] = z
        return x

    def reduce(self, x: ArrayLike) -> np.ndarray:
        """The free genes (P, F) of full genomes ``x`` (D,) or (P, D), clipped to the box."""
        return np.clip(np.atleast_2d(x), self.lower, self.upper)[:, self.free]


def algorithm(settings: OptimizerSettings, problem: Problem, z0: np.ndarray, seed: int,
              generations: int) -> Algorithm:
    """A pymoo GA (or NSGA-II) set up on ``problem`` from the genes ``z0``."""
    operators = dict(sampling=Population.new("X", z0), crossover=SBX(prob=0.9, eta=15),
                     mutation=PM(eta=20), eliminate_duplicates=ExactDuplicates())
    cls = NSGA2 if settings.algorithm == "nsga2" else GA
    algorithm = cls(pop_size=settings.population, **operators)
    algorithm.setup(problem, seed=seed, termination=("n_gen", generations))
    return algorithm


def problem(dim: int, space: SearchSpace, n_obj: int = 1) -> Problem:
    """The box of the free genes of ``space`` for pymoo, with ``n_obj`` objectives."""
    return Problem(n_var=dim, n_obj=n_obj, xl=space.lower[space.free],
                   xu=space.upper[space.free])


def elite(z: np.ndarray, score: ArrayLike, k: int) -> np.ndarray:
    """The ``k`` best distinct rows of ``z`` by ``score`` (lowest first)."""
    out, seen = [], set()
    for i in np.argsort(score, kind="stable"):
        key = z[i].tobytes()
        if key in seen:
            continue
        seen.add(key)
        out.append(z[i])
        if len(out) == k:
            break
    return np.array(out)


def latin_hypercube(space: SearchSpace, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` free-gene rows spread over the search box by Latin hypercube sampling.

    scipy's sampler is O(n d); pymoo's max-min LHS compares every pair twenty
    times, which alone took a minute for a population of 10,000.
    """
    lo, hi = space.lower[space.free], space.upper[space.free]
    unit = qmc.LatinHypercube(d=len(lo), rng=rng).random(n)
    return lo + unit * (hi - lo)


class ExactDuplicates(DuplicateElimination):
    """Rows equal bit for bit are duplicates: a hash set, O(n).

    pymoo's default (distance <= 1e-16) says the same for genes of order one
    but computes every pairwise distance: 5 s per generation at population 10,000.
    """

    def _do(self, pop, other, is_duplicate):
        seen = set() if other is None else {row.tobytes() for row in other.get("X")}
        for i, row in enumerate(pop.get("X")):
            key = row.tobytes()
            if key in seen:
                is_duplicate[i] = True
            else:
                seen.add(key)
        return is_duplicate
