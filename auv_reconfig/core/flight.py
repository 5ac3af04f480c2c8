"""A whole mission in-process: the mission policy driving the node chain's models (no ROS).

``fly_mission`` is what the node suite does, in one process and without
messages: the truth plant (``plant.Plant``, servos and faults included), the
computed-torque law with integral action, the allocator following the
measured angles and the detected health, the fault detector on the thruster
feedback, and ``policy.MissionPolicy`` making every decision. A refinement the
policy asks for is computed at once by ``refine`` (a callable: request ->
(Answer, wall s)) and delivered after that wall time at ``real_time_factor``
(what a mission at that speed would see), at least ``min_answer`` s later;
``refine=None`` flies the plan with no optimizer. The in-process fault study
(``core.recovery``) and the tests fly missions this way.
"""

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from .allocation import Allocator
from .blend import LinearBlend
from .configuration import PropulsionConfig
from .faults import FaultDetector, ThrusterFault
from .plan import Plan
from .plant import ControlLaw, Plant
from .policy import (
    Answer,
    Apply,
    Ask,
    Cancel,
    Finished,
    MissionPolicy,
    Note,
    Observation,
    PolicySettings,
    Request,
    SetCurrent,
    Started,
)
from .rollout import BatchResult, initial_state
from .settings import OptimizerSettings
from .tasks import Task
from .uncertainty import Perturbation
from .vehicle import Vehicle

# What fly_mission's ``refine`` is: a request -> (the answer, the wall s it took).
Refine: TypeAlias = Callable[[Request], tuple[Answer, float]]


@dataclass
class Flight:
    """What ``fly_mission`` returns: the policy (records, events, verdict) and a trace."""

    policy: MissionPolicy
    # (t, level, text)
    notes: list[tuple[float, str, str]] = field(default_factory=list)
    # (t, step, Apply)
    applied: list[tuple[float, int, Apply]] = field(default_factory=list)
    # (t, step, thruster index, fault)
    detections: list[tuple[float, int, int, ThrusterFault]] = field(default_factory=list)
    # (t, Request)
    asks: list[tuple[float, Request]] = field(default_factory=list)
    # (t, task index, ise, energy, steps)
    injected: list[tuple[float, int, float, float, int]] = field(default_factory=list)
    steps: int = 0

    def rest(self, n: int = 0) -> tuple[float, float]:
        """(rms m, energy J) of the task the ``n``-th injected fault hit, from the fault on."""
        t, index, ise, energy, steps = self.injected[n]
        m = self.policy.records[index].metrics
        assert m is not None  # a fault is injected into a running task: it has metrics
        left = m.steps - steps
        return (math.sqrt((m.ise - ise) / (left * m.dt)) if left > 0 else math.nan,
                m.energy - energy)


def fly_mission(vehicle: Vehicle, tasks: Sequence[Task], plan: Plan,
                settings: PolicySettings | None = None, initial: PropulsionConfig | None = None,
                perturbation: Perturbation | None = None,
                faults: Sequence[tuple[str, float, ThrusterFault]] = (),
                refine: Refine | None = None, real_time_factor: float = 5.0,
                min_answer: float = 0.5, tolerances: Mapping[str, float] | None = None,
                search_rate_hz: float = 20.0, blend_time: float = 0.5,
                max_steps: int = 10_000_000) -> Flight:
    """Fly ``tasks`` with ``plan`` under the mission policy; a Flight.

    ``faults``: (task name, s into the task, ThrusterFault) injected into the
    plant when due. ``initial``: the configuration before the first task
    (default: the vehicle's baseline); the vehicle starts at rest at the first
    task's start with it. As the controller node does, a new configuration's
    gains and current estimate blend in over ``blend_time`` s while its tracking
    point switches at once (it comes with its reference).
    """
    initial = initial or vehicle.baseline_configuration
    policy = MissionPolicy(vehicle, tasks, plan, settings, initial, tolerances, search_rate_hz)
    dt = tasks[0].dt
    plant = Plant(vehicle, dt, initial.azimuth, initial.elevation, tasks[0].current,
                  perturbation)
    x0 = initial_state(tasks[0], initial.tracking_point)
    plant.reset(x0[:6], x0[6:])
    law = ControlLaw(vehicle)
    alloc = Allocator(vehicle.thrusters, vehicle.allocation_weights, plant.azimuth,
                      plant.elevation)
    detector = FaultDetector(vehicle.thrusters, dt)
    known = policy.health
    cfg = initial
    gains = LinearBlend(np.r_[initial.kp, initial.kd, initial.ki, tasks[0].current],
                        blend_time)
    w = np.zeros(6)
    ref = (x0[:6], np.zeros(6), np.zeros(6))
    last_command = None
    pending: list[tuple[float, Request, Answer]] = []  # (due sim s, Request, Answer)
    injected = set()
    out = Flight(policy)
    for k in range(max_steps):
        t = k * dt
        found = detector.update(last_command, plant.thrust, plant.azimuth, plant.elevation,
                                plant.azimuth_target, plant.elevation_target)
        actions = []
        for i, fault in found:
            known = known.with_fault(i, fault, plant.azimuth[i], plant.elevation[i])
            alloc.set_efficiency(known.efficiency)
            out.detections.append((t, k, i, fault))
            actions += policy.fault(known, t, fault.describe())
        if not (np.array_equal(plant.azimuth, alloc.azimuth)
                and np.array_equal(plant.elevation, alloc.elevation)):
            alloc.set_angles(plant.azimuth, plant.elevation)  # the allocator follows them
        eta_m, nu_m = plant.measured()
        g = gains.value(t)
        tau, e = law(eta_m, nu_m, *ref, g[0:6], g[6:12], cfg.tracking_point, g[18:21], w)
        result = alloc.solve(tau)
        if k == 0:
            plant.x[12:] = plant.efficiency * result.thrust  # the rollout's convention
        # What the supervisor sees: the odometry (measured, noisy when the truth has noise).
        ref, more = policy.step(Observation(t, eta_m, nu_m, plant.thrust, plant.azimuth,
                                            plant.elevation, wall=t, rtf=real_time_factor,
                                            integral=w))
        actions += more
        w = law.integrate(w, e, g[12:18], dt, result.saturated)
        for due, req, answer in [p for p in pending if p[0] <= t]:
            pending.remove((due, req, answer))
            actions += policy.answered(req, answer, wall=t)
        while actions:
            a = actions.pop(0)
            if isinstance(a, Apply):
                cfg = a.config
                plant.set_angle_targets(cfg.azimuth, cfg.elevation)
                target = gains.target
                target[:18] = np.r_[cfg.kp, cfg.kd, cfg.ki]
                gains.set(target, t + dt)
                w = np.zeros(6)  # a new configuration clears the integral (controller node)
                out.applied.append((t, k, a))
            elif isinstance(a, SetCurrent):
                plant.set_current(a.planned)
                target = gains.target
                target[18:21] = a.estimate
                gains.set(target, t + dt)
            elif isinstance(a, Ask):
                out.asks.append((t, a.request))
                if refine is None:
                    actions += policy.failed(a.request, 'no optimizer', wall=t)
                    continue
                answer, wall = refine(a.request)
                due = t + max(min_answer, wall * real_time_factor)
                pending.append((due, a.request, answer))
            elif isinstance(a, Cancel):
                pending = [p for p in pending if p[1].id != a.request.id]
                actions += policy.failed(a.request, f'cancelled: {a.why}', wall=t)
            elif isinstance(a, Note):
                out.notes.append((t, a.level, a.text))
            elif isinstance(a, (Started, Finished)):
                pass
        r = policy.record
        if r is not None and policy.phase == 'run':
            for j, (name, at, fault) in enumerate(faults):
                if j not in injected and name == r.name and t - r.t_start >= at:
                    injected.add(j)
                    plant.inject_fault(fault)
                    m = r.metrics
                    assert m is not None  # every task's record is made with its metrics
                    out.injected.append((t, policy.index, m.ise, m.energy, m.steps))
        out.steps = k + 1
        if policy.verdict is not None:
            return out
        last_command = result.thrust
        plant.step(result.thrust)
    raise RuntimeError(f'the mission did not end within {max_steps} steps')


def refiner(vehicle: Vehicle, settings: OptimizerSettings) -> Refine:
    """A ``refine`` callable for ``fly_mission``: the optimizer node's search, in-process."""
    import dataclasses

    from .refinement import answer_of, refine

    def run(req):
        s = dataclasses.replace(settings, deadline=req.deadline)
        ref = refine(vehicle, req.task, req.baseline, s, req.search_rate_hz,
                     health=req.health if req.health.any_fault else None, x0=req.x0,
                     hold_tracking_point=req.hold_tracking_point)
        return answer_of(ref), ref.wall_time

    return run


def refly(vehicle: Vehicle, task: Task, config: PropulsionConfig, x0: ArrayLike,
          w0: ArrayLike | None = None, thrust0: ArrayLike | None = None,
          estimate: ArrayLike | None = None,
          perturbation: Perturbation | None = None) -> BatchResult:
    """The rollout of one task as the loop flew it: a BatchResult of one lane.

    From state ``x0`` (12,), integral ``w0`` and thrust ``thrust0``, with the
    controller's current ``estimate`` (default: the task's planned current) while
    the plant has the planned current plus the ``perturbation``'s error (default:
    the nominal model; its sensor noise is left out: the loop's and the rollout's
    draws differ).
    """
    import dataclasses

    from .rollout import Rollout
    from .uncertainty import Ensemble, Perturbation

    planned = np.asarray(task.current, dtype=float)
    estimate = planned if estimate is None else np.asarray(estimate, dtype=float)
    p = perturbation or Perturbation.nominal(vehicle.thrusters.n)
    truth = dataclasses.replace(p, current_error=np.asarray(p.current_error, dtype=float)
                                + planned - estimate, noise_seed=-1)
    flown = dataclasses.replace(task, current=tuple(float(v) for v in estimate))
    return Rollout(vehicle, flown).run([config], x0=np.asarray(x0, dtype=float), w0=w0,
                                       thrust0=thrust0, ensemble=Ensemble.of([truth]))


def interruptions(flight: Flight) -> list[float]:
    """Sim s from each task's change to its start (the first: from the mission start)."""
    return [r.t_start - r.t_change for r in flight.policy.records if math.isfinite(r.t_start)]
