"""Batched scoring of genomes on one task over an ensemble of truth plants.

``Scorer`` runs the batched rollout (``rollout.Rollout``) on chunks of
candidates and turns the lanes into the objective of ``objective``; ``Alarm``
stops the kernels at a deadline or a cancel (they look at its flag every
``kernels.STOP_EVERY`` control steps); ``evaluate`` / ``evaluate_ensemble``
score given configurations.
"""

import threading
import time
from collections.abc import Callable, Iterable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .configuration import PropulsionConfig
from .faults import ThrusterHealth
from .objective import EnsembleFitness, Fitness, aggregate, lane_objectives
from .rollout import BatchResult, Rollout
from .settings import OptimizerSettings
from .tasks import Task
from .uncertainty import Ensemble, Perturbation, corners
from .vehicle import Vehicle

# Lane-steps per evaluation chunk: about 0.1 s of rollout on two cores.
CHUNK_LANE_STEPS = 400_000
# The answer's last rollouts (the configuration in use and the chosen one, on the nominal
# model and on the search's plants) come after the search: the search leaves them
# TAIL_SAFETY times what they cost at the pace the search's own batches ran at (s per
# lane-step, which says how loaded the machine is), DEFAULT_PACE until one was measured.
TAIL_SAFETY = 3.0
DEFAULT_PACE = 2e-7  # s per lane-step: a quiet core


class Scorer:
    """Batched evaluation of genomes on one task over an ensemble, with the penalties above.

    ``health`` is the thrusters' health as known (and assumed true) for this
    search; ``x0`` (12,) an initial state for every candidate (None: each starts
    with its tracking point on the reference).
    """

    def __init__(self, vehicle: Vehicle, task: Task, settings: OptimizerSettings,
                 ensemble: Ensemble | None = None, health: ThrusterHealth | None = None,
                 x0: ArrayLike | None = None, kernel: str = "auto"):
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
        self.pace: float | None = None  # s of wall time per lane-step of the last large batch

    @property
    def chunk(self) -> int:
        """Candidates per evaluation chunk."""
        return max(1, CHUNK_LANE_STEPS // max(1, self.ensemble.size * self.rollout.steps))

    def _run(self, x, ensemble, ise_limit=np.inf, stop=None):
        t0 = time.perf_counter()
        r = self.rollout.run(x, x0=self.x0, ise_limit=ise_limit, ensemble=ensemble,
                             health=self.health, stop=stop)
        if len(r.stopped) >= 16:  # a stopped lane's steps were paid for too
            self.pace = (time.perf_counter() - t0) / max(1.0, float(r.steps_done.sum()))
        return r

    def tail(self, rows: int = 1) -> float:
        """Wall s to leave for the answer's last rollouts of ``rows`` rows (see TAIL_SAFETY)."""
        pace = DEFAULT_PACE if self.pace is None else self.pace
        return TAIL_SAFETY * pace * rows * (self.ensemble.size + 1) * self.rollout.steps

    def objectives(self, x: ArrayLike, ise_limit: float = np.inf, alarm: "Alarm | None" = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, BatchResult | None, np.ndarray]:
        """(f_track, f_energy, J, result, done) for genome rows ``x`` over the ensemble.

        Arrays are per candidate (the ensemble aggregate) of the rows ``done``
        (indices into ``x``, in order) that were evaluated whole: all of them,
        unless ``alarm`` (an :class:`Alarm`) rang — between chunks or inside one,
        where the candidates with a lane it stopped do not count. ``result`` is
        the lanes' BatchResult of those rows. Candidates stopped at ``ise_limit``
        are scored with the ISE they had gathered over the whole task's duration
        (a lower bound of their RMS, so they are never flattered) and their energy
        extrapolated.
        """
        x = np.atleast_2d(x)
        stop = None if alarm is None else alarm.flag
        parts, done_rows = [], []
        at = 0
        while at < x.shape[0] and not (alarm is not None and alarm.rang):
            chunk = x[at:at + self.chunk]
            r = self._run(chunk, self.ensemble, ise_limit, stop)
            whole = np.flatnonzero(~r.grid(r.stopped).any(axis=1))
            if len(whole) < chunk.shape[0]:
                r = _take(r, whole)
            parts.append(r)
            done_rows.append(at + whole)
            at += chunk.shape[0]
        done = np.concatenate(done_rows) if done_rows else np.zeros(0, dtype=int)
        self.evaluations += len(done)
        if not len(done):
            empty = np.zeros(0)
            return empty, empty, empty, None, done
        r = _concat(parts)
        f_track, f_energy, total, _, _ = lane_objectives(r, self.rollout.steps, self.settings)
        s = self.settings
        agg = [aggregate(r.grid(v), s) for v in (f_track, f_energy, total)]
        return agg[0], agg[1], agg[2], r, done

    def fitness(self, x: ArrayLike, ensemble: Ensemble | None = None) -> list[Fitness]:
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

    def judge(self, x: ArrayLike, ensemble: Ensemble, alarm: "Alarm | None" = None,
              first: int = 1) -> tuple[np.ndarray, int]:
        """Objective J of genome rows ``x`` over ``ensemble``, in chunks, first rows first.

        Returns (J (len(x),), done): rows past ``done`` were not judged (J inf)
        because ``alarm`` rang (between chunks, or inside one: a row with a lane
        it stopped is not judged, nor any after it). The first chunk holds at
        least ``first`` rows, so that they are judged together or not at all.
        """
        x = np.atleast_2d(x)
        out = np.full(x.shape[0], np.inf)
        step = max(1, CHUNK_LANE_STEPS // max(1, ensemble.size * self.rollout.steps))
        done = 0
        stop = None if alarm is None else alarm.flag
        while done < x.shape[0]:
            if alarm is not None and alarm.rang:
                break
            chunk = x[done:done + (step if done else max(step, first))]
            r = self._run(chunk, ensemble, stop=stop)
            _, _, total, _, _ = lane_objectives(r, self.rollout.steps, self.settings)
            score = aggregate(r.grid(total), self.settings)
            stopped = np.flatnonzero(r.grid(r.stopped).any(axis=1))
            whole = stopped[0] if len(stopped) else chunk.shape[0]
            out[done:done + whole] = score[:whole]
            done += whole
            if whole < chunk.shape[0]:
                break
        self.evaluations += done
        return out, done

    def ensemble_fitness(self, x: ArrayLike, ensemble: Ensemble | None = None
                         ) -> list[EnsembleFitness]:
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


_LANE_FIELDS = ("ise", "rms", "energy", "saturation", "diverged", "truncated", "steps_done",
                "final", "rms_origin", "rms_bow", "max_roll", "max_pitch", "max_error",
                "stopped")


def _concat(parts):
    """One BatchResult of several (lanes one after the other)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    fields = {name: np.concatenate([getattr(p, name) for p in parts]) for name in _LANE_FIELDS}
    return type(first)(duration=first.duration, members=first.members, **fields)


def _take(r, rows):
    """The BatchResult of candidates ``rows`` of ``r`` (every member's lane of each)."""
    lanes = (np.asarray(rows)[:, None] * r.members + np.arange(r.members)).ravel()
    fields = {name: getattr(r, name)[lanes] for name in _LANE_FIELDS}
    return type(r)(duration=r.duration, members=r.members, **fields)


class Alarm:
    """The stop flag of a search's rollouts: set at ``deadline`` or once ``cancel`` is set.

    A thread watches the clock (``time.perf_counter``) and the cancel event while the
    kernels run (they release the GIL) and sets ``flag[0]``; the kernels look at it
    every ``kernels.STOP_EVERY`` steps. ``reserve()`` (s), when given, is asked at every
    look and moves the deadline earlier by what it says (the time the work after the
    alarm needs). Use as a context manager; ``deadline`` None and ``cancel`` None give a
    flag that is never set and no thread.
    """

    POLL = 0.01  # s between looks at the clock and the cancel event

    def __init__(self, deadline: float | None = None, cancel: threading.Event | None = None,
                 reserve: Callable[[], float] | None = None):
        self.flag = np.zeros(1, dtype=np.int64)
        self._deadline = deadline
        self._reserve = reserve
        self._cancel = cancel
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "Alarm":
        if self._deadline is not None or self._cancel is not None:
            self._thread = threading.Thread(target=self._watch, name="search-alarm",
                                            daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        self._done.set()
        if self._thread is not None:
            self._thread.join()
        return False

    @property
    def rang(self) -> bool:
        """True once the flag is set (the deadline passed or the search was cancelled)."""
        return bool(self.flag[0])

    def due(self) -> float | None:
        """The deadline now (``time.perf_counter`` value, the reserve taken off), or None."""
        if self._deadline is None:
            return None
        return self._deadline - (self._reserve() if self._reserve is not None else 0.0)

    def _watch(self):
        while not self._done.is_set():
            due = self.due()
            if (self._cancel is not None and self._cancel.is_set()) or (
                    due is not None and time.perf_counter() >= due):
                self.flag[0] = 1
                return
            wait = self.POLL if due is None else min(self.POLL,
                                                     max(0.0, due - time.perf_counter()))
            self._done.wait(wait)


def evaluate(vehicle: Vehicle, task: Task, configs: Iterable[PropulsionConfig],
             settings: OptimizerSettings | None = None, ensemble: Ensemble | None = None,
             health: ThrusterHealth | None = None) -> list[Fitness]:
    """Fitness of each configuration on ``task`` (list): nominal plant unless ``ensemble``."""
    settings = settings or OptimizerSettings()
    x = np.array([c.to_vector() for c in configs])
    return Scorer(vehicle, task, settings, health=health).fitness(x, ensemble)


def evaluate_ensemble(vehicle: Vehicle, task: Task, configs: Iterable[PropulsionConfig],
                      ensemble: Ensemble, settings: OptimizerSettings | None = None,
                      health: ThrusterHealth | None = None) -> list[EnsembleFitness]:
    """EnsembleFitness of each configuration on ``task`` over ``ensemble`` (list)."""
    settings = settings or OptimizerSettings()
    x = np.array([c.to_vector() for c in configs])
    return Scorer(vehicle, task, settings, ensemble, health=health).ensemble_fitness(x)


def worst_corners(scorer: Scorer, x: np.ndarray, vehicle: Vehicle, k: int) -> list[Perturbation]:
    """The ``k`` corners of the uncertainty block on which genome ``x`` scores worst."""
    cs = corners(vehicle.uncertainty, vehicle.thrusters.n)
    r = scorer.rollout.run(x, x0=scorer.x0, ensemble=Ensemble.of(cs), health=scorer.health)
    _, _, total, _, _ = lane_objectives(r, scorer.rollout.steps, scorer.settings)
    scorer.evaluations += 1
    return [cs[i] for i in np.argsort(-total, kind="stable")[:k]]


def validating(settings: OptimizerSettings, vehicle: Vehicle) -> bool:
    """True when the answer is checked on the uncertainty block's corners too."""
    return (settings.validate == "corners" and settings.ensemble > 1
            and vehicle.uncertainty.any)
