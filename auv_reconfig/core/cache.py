"""Optimisation results kept for reuse, keyed by what the search was asked."""

import hashlib
import json
import threading
from collections.abc import Iterable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .faults import ThrusterHealth
from .files import write_atomic
from .objective import EnsembleFitness, Fitness
from .packs import problem_arrays
from .settings import OptimizerSettings
from .tasks import Task
from .vehicle import Vehicle


class ResultCache:
    """Optimisation results keyed by a hash of (vehicle, task, GA settings, seed, start).

    In memory, and also as JSON files under ``directory`` when one is given, so a
    mission flown again (or an offline design run) reuses earlier work.
    """

    def __init__(self, directory: str | Path | None = None):
        self.directory = Path(directory) if directory else None
        self._entries: dict[str, dict[str, Any]] = {}
        self._lock = threading.Lock()
        if self.directory:
            self.directory.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def problem_key(vehicle: Vehicle, task: Task, health: ThrusterHealth | None = None,
                    x0: ArrayLike | None = None) -> str:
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
    def run_key(problem_key: str, settings: OptimizerSettings, start_genome: ArrayLike) -> str:
        """Hash of one run: problem, settings (seed included) and warm-start genome."""
        h = hashlib.sha256(problem_key.encode())
        s = asdict(settings)
        s.pop("deadline", None)  # a deadline changes how far a run gets, not what it seeks
        h.update(json.dumps(s, sort_keys=True).encode())
        h.update(np.ascontiguousarray(start_genome, dtype=float).tobytes())
        return h.hexdigest()[:32]

    def get(self, run_key: str) -> dict[str, Any] | None:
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

    def put(self, run_key: str, problem_key: str, genome: Iterable[float], fitness: Fitness,
            generations: int, evaluations: int, ensemble: EnsembleFitness | None = None
            ) -> None:
        """Store a result."""
        entry = {"problem": problem_key, "genome": list(map(float, genome)),
                 "fitness": asdict(fitness), "generations": generations,
                 "evaluations": evaluations,
                 "ensemble": asdict(ensemble) if ensemble is not None else None}
        with self._lock:
            self._entries[run_key] = entry
        if self.directory:
            write_atomic(self.directory / f"{run_key}.json", json.dumps(entry))

    def warm_starts(self, problem_key: str) -> list[np.ndarray]:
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
