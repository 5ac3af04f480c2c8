"""What a thruster failure costs, and what each answer to it gives back.

A task is flown in-process and one thruster dies at ``fault_time`` into it.
Four answers are compared over the rest of the task:

* ``none``: no reaction: the allocator keeps commanding the dead thruster
  (the node chain, ``plant.NodeChain``, its detector off);
* ``reallocate``: the fault is detected from the thruster feedback and the
  allocator flies without the thruster, same configuration (``NodeChain``);
* ``contingency``: the mission policy (``policy.MissionPolicy`` through
  ``flight.fly_mission``, as the supervisor runs it) applies the plan's
  contingency for that thruster and task at the next control step;
* ``refined``: the same, and the policy's live refinement of the rest of the
  task from the contingency, applied when it beats it on the same plants; the
  answer comes after the search's wall time at ``real_time_factor`` (what a
  mission at that speed would see).

Figures per case: RMS over the rest of the task (from the fault), the time
from the fault to its detection and to the new configuration, the search's
wall time and generations.
"""

import math
from collections.abc import Iterable
from typing import cast

from .configuration import PropulsionConfig
from .faults import ThrusterFault
from .flight import fly_mission, refiner
from .plan import Plan
from .plant import NodeChain, TaskMetrics
from .policy import Apply, PolicySettings
from .rollout import initial_state
from .settings import OptimizerSettings
from .tasks import Task
from .vehicle import Vehicle

STRATEGIES = ("none", "reallocate", "contingency", "refined")


def _chain(vehicle, task, config, fault, fault_time, detect):
    chain = NodeChain(vehicle, task, config, initial_state(task, config.tracking_point),
                      detect=detect)
    ref_p, ref_v, ref_a = task.reference()
    k_fault = int(round(fault_time / task.dt))
    rest = None
    t_detected = math.nan
    for k in range(task.steps):
        if k == k_fault:
            chain.plant.inject_fault(fault)
            rest = TaskMetrics(vehicle, task.dt)
        seen = len(chain.detections)
        chain.step(ref_p[k], ref_v[k], ref_a[k])
        if len(chain.detections) > seen and math.isnan(t_detected):
            t_detected = k * task.dt
        if rest is not None:
            rest.add(*chain.last)
    return {"rms_rest": rest.rms, "energy_rest": rest.energy, "rms_task": chain.metrics.rms,
            "t_detected": t_detected, "t_applied": math.nan, "search_wall_s": math.nan,
            "generations": 0}


def _policy(vehicle, task, plan, fault, fault_time, settings, rtf):
    flight = fly_mission(vehicle, [task], plan, PolicySettings(lookahead=settings is not None),
                         initial=plan.configuration(task.name),
                         faults=[(task.name, fault_time, fault)],
                         refine=None if settings is None else refiner(vehicle, settings),
                         real_time_factor=rtf)
    t_fault = flight.injected[0][0]
    start = flight.policy.records[0].t_start
    rms, energy = flight.rest()
    detected = [t for t, *_ in flight.detections]
    live = [(t, a) for t, _, a in flight.applied if isinstance(a, Apply) and a.live]
    refined = [(t, a) for t, a in live if a.source == "refined"]
    answers = [e for e in flight.policy.events if e.trigger == "fault" and e.info]
    return {"rms_rest": rms, "energy_rest": energy,
            "rms_task": flight.policy.records[0].metrics.rms,
            "t_detected": (detected[0] - start) if detected else math.nan,
            "t_applied": (live[0][0] - start) if live else math.nan,
            "t_refined": (refined[0][0] - start) if refined else math.nan,
            "fault_at": t_fault - start,
            "search_wall_s": answers[0].info.get("wall_time", math.nan) if answers else math.nan,
            "generations": answers[0].info.get("generations", 0) if answers else 0}


def fly_with_fault(vehicle: Vehicle, task: Task, plan: Plan, fault: ThrusterFault,
                   fault_time: float, strategy: str, settings: OptimizerSettings | None = None,
                   real_time_factor: float = 5.0) -> dict[str, float | str]:
    """Fly ``task`` with ``fault`` at ``fault_time`` s and answer by ``strategy``; a dict.

    ``plan``: the mission plan holding the task's configuration and contingencies;
    ``settings``: the refinement's OptimizerSettings (``refined`` only).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    config = plan.configuration(task.name)
    if strategy in ("none", "reallocate"):
        info = _chain(vehicle, task, config, fault, fault_time, strategy == "reallocate")
    else:
        info = _policy(vehicle, task, plan, fault, fault_time,
                       settings if strategy == "refined" else None, real_time_factor)
        fault_time = info.pop("fault_at")
    info.update({"fault": fault.describe(), "strategy": strategy, "t_fault": fault_time})
    info["detected_after_s"] = info["t_detected"] - fault_time
    info["applied_after_s"] = info["t_applied"] - fault_time
    return info


def recovery_table(vehicle: Vehicle, task: Task, plan: Plan, thrusters: Iterable[str],
                   fault_fraction: float = 0.5, settings: OptimizerSettings | None = None,
                   real_time_factor: float = 5.0) -> list[dict[str, float | str]]:
    """Rows of ``fly_with_fault`` for each thruster of ``thrusters`` and each strategy."""
    rows = []
    t_fault = fault_fraction * task.total_duration()
    for name in thrusters:
        fault = ThrusterFault(name, "dead", efficiency=0.0)
        for strategy in STRATEGIES:
            rows.append({"thruster": name, **fly_with_fault(
                vehicle, task, plan, fault, t_fault, strategy, settings, real_time_factor)})
    return rows


def healthy_reference(vehicle: Vehicle, task: Task, config: PropulsionConfig,
                      fault_fraction: float = 0.5) -> float:
    """RMS over the same stretch of the task without any fault (the baseline of the table)."""
    chain = NodeChain(vehicle, task, config, initial_state(task, config.tracking_point))
    ref = task.reference()
    k_fault = int(round(fault_fraction * task.total_duration() / task.dt))
    rest = None
    for k in range(task.steps):
        if k == k_fault:
            rest = TaskMetrics(vehicle, task.dt)
        chain.step(ref[0][k], ref[1][k], ref[2][k])
        if rest is not None:
            assert chain.last is not None  # set by the step just taken
            rest.add(*chain.last)
    # rest stays None only when fault_fraction puts the stretch past the task's end.
    return cast(TaskMetrics, rest).rms
