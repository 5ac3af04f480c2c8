"""What a thruster failure costs, and what each answer to it gives back.

A task is flown by the node chain in-process (``plant.NodeChain``: control law,
allocator with fault detection, truth plant) and one thruster dies at
``fault_time`` into it. Three answers are compared over the rest of the task:

* ``none``: no reaction: the allocator keeps commanding the dead thruster;
* ``reallocate``: the fault is detected from the thruster feedback and the
  allocator flies without the thruster, same configuration;
* ``reoptimise``: re-allocation, then the optimizer searches the rest of the
  task over the healthy thrusters (the dead one's angles held, every candidate
  flown with the known health) and the answer is applied live: its servo
  targets and gains take effect while the vehicle flies on. The answer comes
  after the search's wall time at ``real_time_factor`` (what a mission at that
  speed would see), at least ``min_answer`` s of sim time after the detection.

Figures per case: RMS over the rest of the task (from the fault), the time
from the fault to its detection and to the new configuration, the search's
wall time and generations.
"""

import math

from .faults import ThrusterFault
from .optimizer import optimize
from .plant import NodeChain, TaskMetrics
from .rollout import initial_state

STRATEGIES = ("none", "reallocate", "reoptimise")


def fly_with_fault(vehicle, task, config, fault, fault_time, strategy, settings=None,
                   real_time_factor=5.0, min_answer=1.0):
    """Fly ``task`` with ``fault`` at ``fault_time`` s and answer by ``strategy``; a dict."""
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    chain = NodeChain(vehicle, task, config, initial_state(task, config.tracking_point),
                      detect=strategy != "none")
    ref_p, ref_v, ref_a = task.reference()
    k_fault = int(round(fault_time / task.dt))
    rest = None
    info = {"fault": fault.describe(), "strategy": strategy, "t_fault": fault_time,
            "t_detected": math.nan, "t_applied": math.nan, "search_wall_s": math.nan,
            "generations": 0}
    pending = None  # (step at which the answer applies, configuration)
    for k in range(task.steps):
        if k == k_fault:
            chain.plant.inject_fault(fault)
            rest = TaskMetrics(vehicle, task.dt)
        seen = len(chain.detections)
        chain.step(ref_p[k], ref_v[k], ref_a[k])
        if len(chain.detections) > seen and math.isnan(info["t_detected"]):
            info["t_detected"] = k * task.dt
            if strategy == "reoptimise" and settings is not None:
                pending = _reoptimise(vehicle, task, chain, k, settings, real_time_factor,
                                      min_answer, info)
        if pending is not None and k + 1 == pending[0]:
            chain.apply(pending[1])
            info["t_applied"] = (k + 1) * task.dt
            pending = None
        if rest is not None:
            rest.add(*chain.last)
    info["rms_rest"] = rest.rms if rest is not None else math.nan
    info["rms_task"] = chain.metrics.rms
    info["energy_rest"] = rest.energy if rest is not None else math.nan
    info["detected_after_s"] = info["t_detected"] - fault_time
    info["applied_after_s"] = info["t_applied"] - fault_time
    return info


def _reoptimise(vehicle, task, chain, k, settings, rtf, min_answer, info):
    """Ask the optimizer for the rest of the task from where the answer will apply."""
    guess = max(min_answer, 2.0)  # sim s: first guess of the answer's arrival
    t0 = min((k + 1) * task.dt + guess, task.total_duration() - 2 * task.dt)
    result = optimize(vehicle, task.rest(t0), chain.config, settings,
                      health=chain.known)
    delay = max(min_answer, result.wall_time * rtf)
    info["search_wall_s"] = result.wall_time
    info["generations"] = result.generations_done
    step = min(k + 1 + int(math.ceil(delay / task.dt)), task.steps - 1)
    return step, result.best


def recovery_table(vehicle, task, config, thrusters, fault_fraction=0.5, settings=None,
                   real_time_factor=5.0):
    """Rows of ``fly_with_fault`` for each thruster of ``thrusters`` and each strategy."""
    rows = []
    t_fault = fault_fraction * task.total_duration()
    for name in thrusters:
        fault = ThrusterFault(name, "dead", efficiency=0.0)
        for strategy in STRATEGIES:
            rows.append({"thruster": name, **fly_with_fault(
                vehicle, task, config, fault, t_fault, strategy, settings,
                real_time_factor)})
    return rows


def healthy_reference(vehicle, task, config, fault_fraction=0.5):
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
            rest.add(*chain.last)
    return rest.rms


