"""Genetic optimisation of the propulsive configuration for one task (seed paper, Section 4).

Genome: every thruster's (azimuth, elevation), the computed-torque gains K_p, K_d
per DOF, the integral gains (as K_i / (K_p K_d)) and the tracking point r_p;
bounds from the vehicle file. Genes whose range is a single value (a fixed
mount), and the angles of a thruster known to be stuck or dead, are held, not
searched.

Scoring (lower is better). Every candidate is simulated over the whole task by
the batched rollout on each of the K truth plants of an ensemble
(``uncertainty.Ensemble``: the same K plants for every candidate of a request,
drawn from its seed; K = 1 is the nominal model alone), starting on the
reference, and every lane gets two normalised objectives

    f_track  = rms / RMS_SCALE + penalty           RMS_SCALE  = 0.1 m
    f_energy = energy / (T · POWER_SCALE) + penalty   POWER_SCALE = 100 W

i.e. tracking in units of a 10 cm inspection tolerance and energy as a mean
power in units of 100 W (about a quarter of the RSM's full-thrust draw). The
penalty is SATURATION_WEIGHT × (fraction of saturated steps) and, for a lane
that diverged or produced NaN, DIVERGENCE_PENALTY × (1 + fraction of the task
not completed), so no candidate ever crashes a run. A lane's objective is
J_k = w_track f_track + w_energy f_energy; a candidate's is the ensemble
aggregate (``settings.OptimizerSettings``: mean + β·worst, or CVaR).

Algorithms: a real-coded GA (pymoo: tournament selection, SBX crossover,
polynomial mutation, elitist survival) on J, or NSGA-II on the aggregated
(f_track, f_energy) with the weighted choice taken from the final front. The
whole population goes through batched rollouts, in chunks so that a deadline
or a cancel is honoured within one chunk (about 0.1 s) even mid-generation;
the search is anytime, warm-started from the current configuration and from
cached results for the same problem, and deterministic: one seed gives one
result whatever the number of threads, since every lane is independent.
"""

import hashlib
import json
import math
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.core.duplicate import DuplicateElimination
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.problems.static import StaticProblem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from scipy.stats import qmc

from .configuration import PropulsionConfig
from .packs import problem_arrays
from .rollout import Rollout
from .settings import ALGORITHMS, LOST_RMS, OptimizerSettings  # noqa: F401 - re-exported
from .uncertainty import Ensemble, corners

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
# Lane-steps per evaluation chunk: about 0.1 s of rollout on two cores.
CHUNK_LANE_STEPS = 400_000
# Share of a deadline the search leaves to the elite's validation on the corners.
VALIDATION_SHARE = 0.25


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


@dataclass
class OptimizationResult:
    """What an optimisation found; ``history`` has the best J after each generation.

    ``best_fitness`` / ``current_fitness`` are on the nominal plant,
    ``best_ensemble`` / ``current_ensemble`` over the request's ensemble.
    """

    best: PropulsionConfig
    best_fitness: Fitness
    current_fitness: Fitness
    generations_done: int
    evaluations: int
    wall_time: float  # s
    cached: bool = False
    history: list = field(default_factory=list)
    pareto: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (f_track, f_energy)
    pareto_rms_energy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    stopped_by: str = "generations"  # or "deadline", "cancel", "cache"
    best_ensemble: EnsembleFitness = None
    current_ensemble: EnsembleFitness = None


def lane_objectives(r, steps, settings):
    """(f_track, f_energy, J, lost) per lane of a BatchResult (module docstring)."""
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


def aggregate(values, settings):
    """A candidate's aggregate of its members' values (P, K) -> (P,)."""
    v = np.asarray(values, dtype=float)
    if v.shape[1] == 1:
        return v[:, 0]
    if settings.aggregate == "cvar":
        tail = max(1, math.ceil(settings.beta * v.shape[1]))
        return np.sort(v, axis=1)[:, -tail:].mean(axis=1)
    return v.mean(axis=1) + settings.beta * v.max(axis=1)


class Scorer:
    """Batched evaluation of genomes on one task over an ensemble, with the penalties above.

    ``health`` is the thrusters' health as known (and assumed true) for this
    search; ``x0`` (12,) an initial state for every candidate (None: each starts
    with its tracking point on the reference).
    """

    def __init__(self, vehicle, task, settings, ensemble=None, health=None, x0=None,
                 kernel="auto"):
        self.vehicle = vehicle
        self.task = task
        self.settings = settings
        self.ensemble = ensemble or Ensemble.draw(vehicle, settings.ensemble, settings.seed,
                                                  settings.sampling)
        self.nominal = Ensemble.nominal(vehicle.thrusters.n)
        self.health = health
        self.x0 = x0
        self.rollout = Rollout(vehicle, task, kernel=kernel)
        self.evaluations = 0

    @property
    def chunk(self):
        """Candidates per evaluation chunk."""
        return max(1, CHUNK_LANE_STEPS // max(1, self.ensemble.size * self.rollout.steps))

    def _run(self, x, ensemble, ise_limit=np.inf):
        return self.rollout.run(x, x0=self.x0, ise_limit=ise_limit, ensemble=ensemble,
                                health=self.health)

    def objectives(self, x, ise_limit=np.inf, deadline=None, cancel=None):
        """(f_track, f_energy, J, result, done) for genome rows ``x`` over the ensemble.

        Arrays are per candidate (the ensemble aggregate); ``result`` is the
        lanes' BatchResult of the evaluated candidates; ``done`` how many
        candidates were evaluated: fewer than ``len(x)`` when ``deadline``
        (``time.perf_counter`` value) passed or ``cancel`` was set between chunks.
        Candidates stopped at ``ise_limit`` are scored with the ISE they had
        gathered over the whole task's duration (a lower bound of their RMS, so
        they are never flattered) and their energy extrapolated.
        """
        x = np.atleast_2d(x)
        parts = []
        done = 0
        while done < x.shape[0]:
            if done and ((deadline is not None and time.perf_counter() >= deadline)
                         or (cancel is not None and cancel.is_set())):
                break
            chunk = x[done:done + self.chunk]
            parts.append(self._run(chunk, self.ensemble, ise_limit))
            done += chunk.shape[0]
        r = _concat(parts)
        self.evaluations += done
        f_track, f_energy, total, _, _ = lane_objectives(r, self.rollout.steps, self.settings)
        s = self.settings
        agg = [aggregate(r.grid(v), s) for v in (f_track, f_energy, total)]
        return agg[0], agg[1], agg[2], r, done

    def fitness(self, x, ensemble=None):
        """Fitness of every genome row of ``x``: on the nominal plant by default."""
        x = np.atleast_2d(x)
        ens = ensemble or self.nominal
        r = self._run(x, ens)
        self.evaluations += x.shape[0]
        f_track, f_energy, total, lost, energy = lane_objectives(r, self.rollout.steps,
                                                                 self.settings)
        g = r.grid
        s = self.settings
        agg = {k: aggregate(g(v), s) for k, v in (("f_track", f_track), ("f_energy", f_energy),
                                                  ("total", total))}
        return [Fitness(ise=float(g(r.ise)[i].mean()), rms=float(g(r.rms)[i].mean()),
                        energy=float(g(energy)[i].mean()),
                        saturation=float(g(r.saturation)[i].mean()),
                        objective=float(agg["total"][i]),
                        diverged=bool(np.any(g(r.diverged | ~np.isfinite(r.ise))[i])),
                        f_track=float(agg["f_track"][i]), f_energy=float(agg["f_energy"][i]),
                        rms_origin=float(g(r.rms_origin)[i].mean()),
                        rms_bow=float(g(r.rms_bow)[i].mean()), lost=bool(np.any(g(lost)[i])))
                for i in range(x.shape[0])]

    def judge(self, x, ensemble, deadline=None, cancel=None, least=1):
        """Objective J of genome rows ``x`` over ``ensemble``, in chunks, first rows first.

        Returns (J (len(x),), done): rows past ``done`` were not judged (J inf)
        because ``deadline`` passed or ``cancel`` was set; the first ``least``
        rows are judged whatever the time.
        """
        x = np.atleast_2d(x)
        out = np.full(x.shape[0], np.inf)
        step = max(1, CHUNK_LANE_STEPS // max(1, ensemble.size * self.rollout.steps))
        done = 0
        while done < x.shape[0]:
            if done >= least and ((deadline is not None and time.perf_counter() >= deadline)
                                  or (cancel is not None and cancel.is_set())):
                break
            chunk = x[done:done + (step if done >= least else max(step, least - done))]
            r = self._run(chunk, ensemble)
            _, _, total, _, _ = lane_objectives(r, self.rollout.steps, self.settings)
            out[done:done + chunk.shape[0]] = aggregate(r.grid(total), self.settings)
            done += chunk.shape[0]
        self.evaluations += done
        return out, done

    def ensemble_fitness(self, x, ensemble=None):
        """EnsembleFitness of each genome row of ``x`` (default ensemble: the search's)."""
        x = np.atleast_2d(x)
        ens = ensemble or self.ensemble
        r = self._run(x, ens)
        self.evaluations += x.shape[0]
        _, _, total, lost, energy = lane_objectives(r, self.rollout.steps, self.settings)
        g = r.grid
        j = aggregate(g(total), self.settings)
        return [EnsembleFitness(
            members=ens.size, objective=float(j[i]), mean_rms=float(g(r.rms)[i].mean()),
            worst_rms=float(g(r.rms)[i].max()), mean_energy=float(g(energy)[i].mean()),
            worst_energy=float(g(energy)[i].max()), mean_rms_bow=float(g(r.rms_bow)[i].mean()),
            worst_rms_bow=float(g(r.rms_bow)[i].max()),
            worst_saturation=float(g(r.saturation)[i].max()), lost=int(g(lost)[i].sum()))
            for i in range(x.shape[0])]


def _concat(parts):
    """One BatchResult of several (lanes one after the other)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    fields = {}
    for name in ("ise", "rms", "energy", "saturation", "diverged", "truncated", "steps_done",
                 "final", "rms_origin", "rms_bow", "max_roll", "max_pitch", "max_error"):
        fields[name] = np.concatenate([getattr(p, name) for p in parts])
    return type(first)(duration=first.duration, members=first.members, **fields)


def evaluate(vehicle, task, configs, settings=None, ensemble=None, health=None):
    """Fitness of each configuration on ``task`` (list): nominal plant unless ``ensemble``."""
    settings = settings or OptimizerSettings()
    x = np.array([c.to_vector() for c in configs])
    return Scorer(vehicle, task, settings, health=health).fitness(x, ensemble)


def evaluate_ensemble(vehicle, task, configs, ensemble, settings=None, health=None):
    """EnsembleFitness of each configuration on ``task`` over ``ensemble`` (list)."""
    settings = settings or OptimizerSettings()
    x = np.array([c.to_vector() for c in configs])
    return Scorer(vehicle, task, settings, ensemble, health=health).ensemble_fitness(x)


class ResultCache:
    """Optimisation results keyed by a hash of (vehicle, task, GA settings, seed, start).

    In memory, and also as JSON files under ``directory`` when one is given, so a
    mission flown again (or an offline design run) reuses earlier work.
    """

    def __init__(self, directory=None):
        self.directory = Path(directory) if directory else None
        self._entries = {}
        self._lock = threading.Lock()
        if self.directory:
            self.directory.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def problem_key(vehicle, task, health=None, x0=None):
        """Hash of the vehicle parameters, its uncertainty, the task, health and start."""
        h = hashlib.sha256()
        for a in problem_arrays(vehicle):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        h.update(json.dumps(asdict(vehicle.uncertainty), sort_keys=True, default=float).encode())
        t = asdict(task)
        t.pop("source", None)
        h.update(json.dumps(t, sort_keys=True, default=float).encode())
        if health is not None and health.any_fault:
            for a in (health.efficiency, health.stuck, health.azimuth, health.elevation):
                h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        if x0 is not None:
            h.update(np.ascontiguousarray(x0, dtype=float).tobytes())
        return h.hexdigest()[:32]

    @staticmethod
    def run_key(problem_key, settings, start_genome):
        """Hash of one run: problem, settings (seed included) and warm-start genome."""
        h = hashlib.sha256(problem_key.encode())
        s = asdict(settings)
        s.pop("deadline", None)  # a deadline changes how far a run gets, not what it seeks
        h.update(json.dumps(s, sort_keys=True).encode())
        h.update(np.ascontiguousarray(start_genome, dtype=float).tobytes())
        return h.hexdigest()[:32]

    def get(self, run_key):
        """The stored entry for ``run_key`` or None."""
        with self._lock:
            if run_key in self._entries:
                return self._entries[run_key]
        if self.directory:
            path = self.directory / f"{run_key}.json"
            try:
                entry = json.loads(path.read_text())
            except (OSError, ValueError):
                return None
            with self._lock:
                self._entries[run_key] = entry
            return entry
        return None

    def put(self, run_key, problem_key, genome, fitness, generations, evaluations,
            ensemble=None):
        """Store a result."""
        entry = {"problem": problem_key, "genome": list(map(float, genome)),
                 "fitness": asdict(fitness), "generations": generations,
                 "evaluations": evaluations,
                 "ensemble": asdict(ensemble) if ensemble is not None else None}
        with self._lock:
            self._entries[run_key] = entry
        if self.directory:
            tmp = self.directory / f".{run_key}.tmp"
            tmp.write_text(json.dumps(entry))
            tmp.replace(self.directory / f"{run_key}.json")

    def warm_starts(self, problem_key):
        """Best genomes of earlier runs on the same problem."""
        with self._lock:
            entries = list(self._entries.values())
        if self.directory:
            for path in sorted(self.directory.glob("*.json")):
                try:
                    entries.append(json.loads(path.read_text()))
                except (OSError, ValueError):
                    continue
        seen, out = set(), []
        for e in entries:
            if e.get("problem") == problem_key:
                g = tuple(e["genome"])
                if g not in seen:
                    seen.add(g)
                    out.append(np.array(g))
        return out


class _Space:
    """Map between full genomes and the free (searched) genes."""

    def __init__(self, bounds, start, n, health=None):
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

    def full(self, z):
        x = np.repeat(self.template[None], z.shape[0], axis=0)
        x[:, self.free] = z
        return x

    def reduce(self, x):
        return np.clip(np.atleast_2d(x), self.lower, self.upper)[:, self.free]


def optimize(vehicle, task, current, settings=None, progress=None, cancel=None, cache=None,
             health=None, x0=None, kernel="auto"):
    """Search the best configuration for ``task`` starting from ``current``.

    Parameters
    ----------
    vehicle, task : core Vehicle and Task
    current : PropulsionConfig
        Configuration in use: warm start and baseline of the answer.
    settings : OptimizerSettings
    progress : callable(generation, generations, evaluations, best: Fitness), optional
        Called after every generation.
    cancel : threading.Event, optional
        When set, the search stops within one evaluation chunk and returns the best so far.
    cache : ResultCache, optional
    health : faults.ThrusterHealth, optional
        Known thruster health: stuck and dead thrusters' angles are held, and every
        candidate is flown with it (default: all healthy).
    x0 : array_like (12,), optional
        Initial state of every candidate (default: its tracking point on the reference).

    Returns
    -------
    OptimizationResult
    """
    settings = settings or OptimizerSettings()
    t0 = time.perf_counter()
    deadline = t0 + settings.deadline if settings.deadline > 0 else None
    n = vehicle.thrusters.n
    # The elite's validation on the corners must fit in the deadline too: the search
    # leaves it a share of the time (it takes what the search leaves over anyway).
    search_deadline = deadline
    if deadline is not None and validating(settings, vehicle):
        search_deadline = t0 + (1.0 - VALIDATION_SHARE) * settings.deadline
    health = health if health is not None and health.any_fault else None
    space = _Space(vehicle.search, current.to_vector(), n, health)
    start = space.template.copy()
    scorer = Scorer(vehicle, task, settings, health=health, x0=x0, kernel=kernel)
    problem_key = run_key = None
    if cache is not None:
        problem_key = ResultCache.problem_key(vehicle, task, health, x0)
        run_key = ResultCache.run_key(problem_key, settings, start)
        hit = cache.get(run_key)
        if hit is not None:
            best_x = np.array(hit["genome"])
            best_fit, current_fit = scorer.fitness(np.vstack([best_x, start]))
            best_ens, current_ens = scorer.ensemble_fitness(np.vstack([best_x, start]))
            best = PropulsionConfig.from_vector(best_x, n, name=f"optimised_{task.name}")
            return OptimizationResult(
                best=best, best_fitness=best_fit, current_fitness=current_fit,
                generations_done=hit["generations"], evaluations=hit["evaluations"],
                wall_time=time.perf_counter() - t0, cached=True, stopped_by="cache",
                best_ensemble=best_ens, current_ensemble=current_ens)
    dim = int(space.free.sum())
    seeds = [start] + (cache.warm_starts(problem_key) if cache is not None else [])
    z_seed = space.reduce(np.array(seeds))[: settings.population]
    rng = np.random.default_rng(settings.seed)
    z_lhs = (latin_hypercube(space, settings.population - len(z_seed), rng)
             if settings.population > len(z_seed) else None)
    z0 = z_seed if z_lhs is None else np.vstack([z_seed, z_lhs])
    problem = _problem(dim, space, n_obj=2 if settings.algorithm == "nsga2" else 1)
    algorithm = _algorithm(settings, problem, z0, settings.seed, settings.generations)
    # Scenario augmentation: halfway, the worst corners of the block for the best so far
    # join the ensemble and the search goes on from its population on the wider set.
    augment_at = (int(round(settings.generations * settings.augment_at))
                  if validating(settings, vehicle) and settings.adversarial > 0 else -1)
    earlier = []  # the elite of the phase before the augmentation (judged again at the end)

    archive_z, archive_f = [], []
    history = []
    stopped_by = "generations"
    best_so_far = None
    best_z = None
    gen_times = []
    generation = 0
    ise_limit = np.inf
    while generation < settings.generations:
        if generation == augment_at and best_z is not None:
            worst = _worst_corners(scorer, space.full(best_z[None]), vehicle,
                                   settings.adversarial)
            scorer.ensemble = Ensemble.of((*scorer.ensemble.members, *worst),
                                          scorer.ensemble.noise)
            # The objective changed: earlier scores are on the smaller set; start again
            # from the current population, and judge the answer on this phase alone.
            algorithm = _algorithm(settings, problem, algorithm.pop.get("X"),
                                   settings.seed + 1, settings.generations - generation)
            earlier = list(_elite(np.vstack(archive_z), np.vstack(archive_f)[:, 2],
                                  settings.elite))
            archive_z, archive_f = [], []
            best_so_far, best_z, ise_limit = None, None, np.inf
        tg = time.perf_counter()
        pop = algorithm.ask()
        z = pop.get("X")
        f_track, f_energy, total, r, done = scorer.objectives(space.full(z), ise_limit,
                                                              search_deadline, cancel)
        if done < len(z):
            # Interrupted inside the generation: keep what was scored, tell pymoo nothing.
            if done:
                archive_z.append(z[:done])
                archive_f.append(np.c_[f_track, f_energy, total,
                                       r.grid(r.rms).mean(axis=1),
                                       r.grid(r.energy).mean(axis=1)])
            stopped_by = "cancel" if cancel is not None and cancel.is_set() else "deadline"
            break
        objectives = np.c_[f_track, f_energy] if settings.algorithm == "nsga2" else total[:, None]
        Evaluator().eval(StaticProblem(problem, F=objectives), pop)
        algorithm.tell(infills=pop)
        rms = r.grid(r.rms).mean(axis=1)
        archive_z.append(z)
        archive_f.append(np.c_[f_track, f_energy, total, rms, r.grid(r.energy).mean(axis=1)])
        i = int(np.argmin(total))
        if best_so_far is None or total[i] < best_so_far.objective:
            best_z = z[i].copy()
            g = r.grid
            best_so_far = Fitness(ise=float(g(r.ise)[i].mean()), rms=float(rms[i]),
                                  energy=float(g(r.energy)[i].mean()),
                                  saturation=float(g(r.saturation)[i].mean()),
                                  objective=float(total[i]),
                                  diverged=bool(np.any(g(r.diverged)[i])),
                                  f_track=float(f_track[i]), f_energy=float(f_energy[i]))
            if not best_so_far.diverged:
                worst = float(g(r.rms)[i].max())
                ise_limit = ((TRUNCATE_FACTOR * max(worst, RMS_SCALE)) ** 2
                             * scorer.rollout.steps * task.dt)
        generation += 1
        history.append(best_so_far.objective)
        if progress is not None:
            progress(generation, settings.generations, scorer.evaluations, best_so_far)
        gen_times.append(time.perf_counter() - tg)
        if cancel is not None and cancel.is_set():
            stopped_by = "cancel"
            break
        # Anytime: stop when the next generation would overrun the deadline.
        if (search_deadline is not None and generation < settings.generations
                and time.perf_counter() + float(np.median(gen_times)) > search_deadline):
            stopped_by = "deadline"
            break

    rows = [start]
    if archive_z:
        all_z = np.vstack(archive_z)
        all_f = np.vstack(archive_f)
        front = NonDominatedSorting().do(all_f[:, :2], only_non_dominated_front=True)
        order = np.argsort(all_f[front, 0])
        pareto, pareto_re = all_f[front][order, :2], all_f[front][order, 3:5]
        # The weighted choice over everything evaluated lies on that front by construction;
        # with validation the elite goes on to the wider set of plants.
        k = settings.elite if validating(settings, vehicle) else 1
        rows += list(space.full(_elite(all_z, all_f[:, 2], k)))
        if earlier:
            rows += list(space.full(np.array(earlier)))
    else:
        pareto, pareto_re = np.zeros((0, 2)), np.zeros((0, 2))
    rows = np.vstack(rows)
    wide = None
    if validating(settings, vehicle) and len(rows) > 2:
        # The elite (best first) on the search's plants plus every corner, in chunks: at
        # the deadline the answer is chosen among the rows judged so far (at least the
        # configuration in use and the search's best).
        judge = Ensemble.of((*scorer.ensemble.members,
                             *corners(vehicle.uncertainty, vehicle.thrusters.n)),
                            scorer.ensemble.noise)
        wide, done = scorer.judge(rows, judge, deadline, cancel, least=2)
        keep = [0, 1 + int(np.argmin(wide[1:done]))]
        rows, wide = rows[keep], wide[keep]
    ens = scorer.ensemble_fitness(rows)
    nom = scorer.fitness(rows)
    current_ens, current_fit = ens[0], nom[0]
    best_x, best_ens, best_fit = start.copy(), current_ens, current_fit
    better = ens[1].objective < current_ens.objective if len(rows) > 1 else False
    if wide is not None:
        better = wide[1] < wide[0]
    if better:
        best_x, best_ens, best_fit = rows[1], ens[1], nom[1]
    # Otherwise the answer is what is flying now: never worse than that.
    best = PropulsionConfig.from_vector(best_x, n, name=f"optimised_{task.name}")
    result = OptimizationResult(
        best=best, best_fitness=best_fit, current_fitness=current_fit,
        generations_done=generation, evaluations=scorer.evaluations,
        wall_time=time.perf_counter() - t0, history=history, pareto=pareto,
        pareto_rms_energy=pareto_re, stopped_by=stopped_by, best_ensemble=best_ens,
        current_ensemble=current_ens)
    if cache is not None and stopped_by == "generations":
        cache.put(run_key, problem_key, best_x, best_fit, generation, scorer.evaluations,
                  best_ens)
    return result


def _algorithm(settings, problem, z0, seed, generations):
    """A pymoo GA (or NSGA-II) set up on ``problem`` from the genes ``z0``."""
    operators = dict(sampling=Population.new("X", z0), crossover=SBX(prob=0.9, eta=15),
                     mutation=PM(eta=20), eliminate_duplicates=_ExactDuplicates())
    cls = NSGA2 if settings.algorithm == "nsga2" else GA
    algorithm = cls(pop_size=settings.population, **operators)
    algorithm.setup(problem, seed=seed, termination=("n_gen", generations))
    return algorithm


def _worst_corners(scorer, x, vehicle, k):
    """The ``k`` corners of the uncertainty block on which genome ``x`` scores worst."""
    cs = corners(vehicle.uncertainty, vehicle.thrusters.n)
    r = scorer.rollout.run(x, x0=scorer.x0, ensemble=Ensemble.of(cs), health=scorer.health)
    _, _, total, _, _ = lane_objectives(r, scorer.rollout.steps, scorer.settings)
    scorer.evaluations += 1
    return [cs[i] for i in np.argsort(-total, kind="stable")[:k]]


def validating(settings, vehicle):
    """True when the answer is checked on the uncertainty block's corners too."""
    return (settings.validate == "corners" and settings.ensemble > 1
            and vehicle.uncertainty.any)


def _elite(z, score, k):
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


def latin_hypercube(space, n, rng):
    """``n`` free-gene rows spread over the search box by Latin hypercube sampling.

    scipy's sampler is O(n d); pymoo's max-min LHS compares every pair twenty
    times, which alone took a minute for a population of 10,000.
    """
    lo, hi = space.lower[space.free], space.upper[space.free]
    unit = qmc.LatinHypercube(d=len(lo), rng=rng).random(n)
    return lo + unit * (hi - lo)


class _ExactDuplicates(DuplicateElimination):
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


def _problem(dim, space, n_obj=1):
    return Problem(n_var=dim, n_obj=n_obj, xl=space.lower[space.free],
                   xu=space.upper[space.free])

