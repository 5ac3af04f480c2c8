"""Reference searches the GA is compared with, each configured as its authors recommend.

* CMA-ES (Hansen's ``cma``): default population λ = 4 + ⌊3 ln n⌋ and IPOP
  restarts (Auger & Hansen 2005: on stagnation restart from a uniform random
  point with twice the population), genes scaled to [0, 1], σ₀ = 0.3, its own
  box handling; the first run starts at the warm start.
* Differential evolution (``scipy.optimize.differential_evolution``): its
  defaults (best1bin, popsize 15 × n, mutation (0.5, 1), recombination 0.7,
  Latin-hypercube initialisation) with the warm start in the first population,
  no polishing (the budget is fixed), as many generations as the budget allows.
* Uniform random search.

All spend a fixed number of evaluations through the same batched rollout and
the same objective J as the GA (``scoring.Scorer``, robust when the settings
ask for an ensemble), from the same warm start, so a comparison at equal
evaluation budget measures the search strategy alone. Each returns
(best J, best-so-far J after every evaluation).
"""

import math

import cma
import numpy as np
from scipy.optimize import differential_evolution

from .configuration import PropulsionConfig
from .scoring import Scorer
from .settings import OptimizerSettings
from .tasks import Task
from .vehicle import Vehicle


class _Budget:
    """Objective over scaled genes u ∈ [0, 1]^n that counts and stops at a budget."""

    def __init__(self, vehicle, task, current, evaluations, settings):
        self.scorer = Scorer(vehicle, task, settings or OptimizerSettings())
        b = vehicle.search
        self.free = b.free
        self.lo, self.hi = b.lower[self.free], b.upper[self.free]
        self.template = np.clip(current.to_vector(), b.lower, b.upper)
        self.u0 = (self.template[self.free] - self.lo) / (self.hi - self.lo)
        self.dim = int(self.free.sum())
        self.left = int(evaluations)
        self.trace = []
        self.best = np.inf

    def __call__(self, u):
        """J of scaled rows ``u`` (k, n); only the first ``left`` rows count (inf after)."""
        u = np.atleast_2d(u)
        k = min(len(u), self.left)
        out = np.full(len(u), np.inf)
        if k > 0:
            x = np.repeat(self.template[None], k, axis=0)
            x[:, self.free] = self.lo + np.clip(u[:k], 0.0, 1.0) * (self.hi - self.lo)
            _, _, total, _, _ = self.scorer.objectives(x)
            out[:k] = total
            for j in total:
                self.best = min(self.best, float(j))
                self.trace.append(self.best)
            self.left -= k
        return out

    def result(self):
        return self.best, np.array(self.trace)


def random_search(vehicle: Vehicle, task: Task, current: PropulsionConfig, evaluations: int,
                  batch: int = 64, seed: int = 0,
                  settings: OptimizerSettings | None = None) -> tuple[float, np.ndarray]:
    """Best J found by uniform sampling (the warm start first); (best J, trace)."""
    f = _Budget(vehicle, task, current, evaluations, settings)
    rng = np.random.default_rng(seed)
    first = True
    while f.left > 0:
        u = rng.uniform(size=(min(batch, f.left), f.dim))
        if first:
            u[0] = f.u0  # the same warm start as the GA
            first = False
        f(u)
    return f.result()


def cmaes_search(vehicle: Vehicle, task: Task, current: PropulsionConfig, evaluations: int,
                 seed: int = 0, settings: OptimizerSettings | None = None, sigma0: float = 0.3,
                 popsize: int | None = None) -> tuple[float, np.ndarray]:
    """Best J found by IPOP-CMA-ES (default λ, doubling on restart); (best J, trace)."""
    f = _Budget(vehicle, task, current, evaluations, settings)
    rng = np.random.default_rng(seed)
    lam = popsize or 4 + int(3 * math.log(f.dim))
    x0 = np.clip(f.u0, 0.0, 1.0)
    run = 0
    while f.left > 0:
        es = cma.CMAEvolutionStrategy(x0, sigma0, {
            "bounds": [0.0, 1.0], "popsize": lam, "seed": int(seed) * 1000 + run + 1,
            "verbose": -9})
        while f.left > 0 and not es.stop():
            u = np.array(es.ask())
            es.tell(list(u), list(f(u)))
        run += 1
        lam *= 2
        x0 = rng.uniform(size=f.dim)
    return f.result()


def de_search(vehicle: Vehicle, task: Task, current: PropulsionConfig, evaluations: int,
              seed: int = 0,
              settings: OptimizerSettings | None = None) -> tuple[float, np.ndarray]:
    """Best J found by scipy's differential evolution at its defaults; (best J, trace)."""
    f = _Budget(vehicle, task, current, evaluations, settings)
    pop = 15 * f.dim
    # scipy evaluates the initial population, then one population per generation.
    maxiter = max(0, evaluations // pop - 1)

    def objective(u):
        return f(np.asarray(u).T)

    differential_evolution(objective, [(0.0, 1.0)] * f.dim, maxiter=maxiter, popsize=15,
                           seed=int(seed), polish=False, vectorized=True, updating="deferred",
                           x0=np.clip(f.u0, 0.0, 1.0), tol=0.0, atol=0.0)
    while f.left > 0:  # budget not divisible by the population: spend the rest at random
        f(np.random.default_rng(seed).uniform(size=(f.left, f.dim)))
    return f.result()
