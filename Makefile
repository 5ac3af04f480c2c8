# Entry points for developers and CI. Every target that runs project code goes
# through tools/env.sh, which sets the ROS overlay and the DDS isolation.

SHELL := /bin/bash
IN_ENV := bash -c 'source tools/env.sh && "$$@"' in-env
PYTEST_ARGS ?=

.PHONY: setup test test-fast mission plan bench results faults study clean

setup:
	tools/setup_env.sh

test: setup
	$(IN_ENV) python -m pytest $(PYTEST_ARGS)

test-fast: setup
	$(IN_ENV) python -m pytest -m "not ros and not system and not slow" $(PYTEST_ARGS)

# The three-task tidal-turbine mission across the node processes (auv_reconfig/app/mission.py),
# 50 Hz control at a real-time factor of 5, recorded to runs/<UTC time>/, flying the plan the
# mission ships (config/plans/tidal_turbine.yaml; make plan computes it); the loop's four
# nodes composed in one process (--composed: about half the loop's CPU, so the search gets
# a core), the optimizer and the recorder in their own.
# PERTURB=seed=3 (or PERTURB=added_mass=1.2,damping=0.8,current_error=0.1:0:0) flies it on
# a truth plant unlike the controller's and the optimizer's model.
MISSION_ARGS ?= --mission config/missions/tidal_turbine.yaml --control-rate 50 --real-time-factor 5 --composed
PERTURB ?=
mission: setup
	$(IN_ENV) python -m auv_reconfig.app.cli mission $(MISSION_ARGS) $(if $(PERTURB),--perturb $(PERTURB))

# The mission plan (auv_reconfig/app/plan.py) on a local Dask cluster (127.0.0.1, one worker
# per core): computed when the mission, vehicle or budget changed, else reused;
# PLAN_ARGS=--force computes it anyway, PLAN_ARGS=--check only says whether it is up to date.
PLAN_MISSION ?= config/missions/tidal_turbine.yaml
PLAN_ARGS ?=
plan: setup
	$(IN_ENV) python -m auv_reconfig.app.cli plan --mission $(PLAN_MISSION) $(PLAN_ARGS)

# The rollout's speed (bench/bench_rollout.py), then the loop's CPU per control step and
# real-time factor across the node processes (bench/bench_loop.py) and what one message
# costs the middleware alone (bench/bench_transport.py); each ends in a BENCH line.
bench: setup
	$(IN_ENV) python bench/bench_rollout.py
	$(IN_ENV) python bench/bench_loop.py
	$(IN_ENV) python bench/bench_transport.py

# results/reconfiguration.{md,json} (the honest study) and results/fault_recovery.{md,json}.
results: setup
	$(IN_ENV) python -m auv_reconfig.app.cli results
	$(IN_ENV) python -m auv_reconfig.app.cli faults

faults: setup
	$(IN_ENV) python -m auv_reconfig.app.cli faults

# A design study, its points as tasks on a local Dask cluster (127.0.0.1, one worker per
# core), into results/studies/<name>/; run again after an interruption to resume it.
STUDY ?= config/studies/stern_pair_current.yaml
STUDY_ARGS ?=
study: setup
	$(IN_ENV) python -m auv_reconfig.app.cli study $(STUDY) $(STUDY_ARGS)

clean:
	rm -rf build install log
