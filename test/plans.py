"""Plans for the tests: made by hand (no search) or computed at a tiny budget.

``hand_plan`` gives every task and contingency a configuration of the
vehicle file, with test-set figures made up, so a policy test runs in a
fraction of a second; ``small_plan`` computes a real one at a budget a test
can afford.
"""

import dataclasses

from auv_reconfig.core.plan import (
    CONTINGENCIES,
    Entry,
    Plan,
    PlanBudget,
    compute_plan,
    contingency_kinds,
    fingerprints,
)

TINY = PlanBudget(population=8, generations=2, ensemble=2, restarts=1, draws=2)


def figures(worst=0.05):
    """Made-up test-set figures of an entry (what ``designs.score_design`` returns)."""
    return {'nominal_rms': worst / 4, 'nominal_rms_bow': worst / 4, 'nominal_energy': 100.0,
            'objective': 1.0, 'test_mean_rms': worst / 2, 'test_worst_rms': worst,
            'test_worst_rms_bow': worst, 'test_mean_energy': 100.0, 'test_plants': 130,
            'lost': 0, 'lost_control': False}


def hand_plan(mission, planned, contingency=None, worst=0.05, flight_rate_hz=50.0):
    """A Plan flying ``planned`` (a config, or task name -> config) everywhere.

    ``contingency`` (default: the same) is every contingency's configuration.
    """
    v = mission.vehicle
    pick = planned if callable(planned) else (lambda name: planned)
    cont = contingency or planned
    cpick = cont if callable(cont) else (lambda name, thr, kind: cont)
    def entry(config, name):
        return Entry(config.renamed(name), 0.0, figures(worst),
                     genome=tuple(config.to_vector()))

    tasks = {t.name: entry(pick(t.name), f'plan_{t.name}') for t in mission.tasks}
    contingencies = {(t.name, thr, kind): entry(cpick(t.name, thr, kind),
                                                f'plan_{t.name}_{thr}_{kind}')
                     for t in mission.tasks for thr in v.thrusters.names
                     for kind in contingency_kinds(v, thr)}
    return Plan(mission.name, v.name, tuple(v.thrusters.names),
                fingerprints(mission, mission.plan_budget), mission.plan_budget,
                mission.search_rate_hz, flight_rate_hz, tasks, contingencies)


def small_plan(mission, budget=TINY, flight_rate_hz=50.0):
    """A real plan of ``mission`` at ``budget`` (its mission's plan budget replaced)."""
    mission = dataclasses.replace(mission, plan_budget=budget)
    return mission, compute_plan(mission, budget, flight_rate_hz)


__all__ = ['CONTINGENCIES', 'TINY', 'figures', 'hand_plan', 'small_plan']
