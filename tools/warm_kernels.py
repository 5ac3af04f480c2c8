"""Compile (or load from numba's on-disk cache) every kernel the suite calls.

Run by tools/setup_env.sh after the build, so the first test or mission does
not stall for a minute of compilation in the middle of a timed control loop.
With ``colcon build --symlink-install`` the installed package is the source
tree, so tests and nodes share one cache. A second run only loads the cache.

The population-vectorised rollout (``core.vkernels``) is compiled once per
thruster count: for the mission's vehicle (4 thrusters) and the BlueROV2 Heavy
(8) the tests also fly. On a machine with two or more cores it is compiled in
a second process while this one compiles the scalar kernels: the two sets
share no compiled code, so the wall time is the longer of the two instead of
their sum (numba's cache files are written atomically by either process).
"""

import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

MISSION = REPO / "config" / "missions" / "tidal_turbine.yaml"
HEAVY = REPO / "config" / "vehicles" / "bluerov2_heavy.yaml"


def _short_task(mission):
    import dataclasses

    return dataclasses.replace(mission.tasks[0], duration=1.0)


def scalar_kernels():
    """The one-vehicle kernels and the scalar rollout, with the argument types the suite uses."""
    import numpy as np

    from auv_reconfig.core.allocation import Allocator
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.plant import ControlLaw, Plant
    from auv_reconfig.core.rollout import Rollout

    mission = load_mission(MISSION)
    vehicle = mission.vehicle
    config = vehicle.baseline_configuration
    task = _short_task(mission)
    Rollout(vehicle, task, kernel="scalar").run([config, config])
    Rollout(vehicle, task).run([config], x0=np.zeros(12), log_index=0)
    Allocator(vehicle.thrusters, vehicle.allocation_weights, config.azimuth,
              config.elevation).solve(np.array([1.0, 0, 0, 0, 0, 0]))
    plant = Plant(vehicle, task.dt, config.azimuth, config.elevation)
    plant.step(np.zeros(vehicle.thrusters.n))
    z = np.zeros(6)
    ControlLaw(vehicle)(z, z, z, z, z, config.kp, config.kd, config.tracking_point)


def vector_kernels():
    """The population-vectorised rollout for each thruster count the suite flies."""
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.rollout import Rollout

    for path in (None, HEAVY):
        mission = load_mission(MISSION, vehicle_path=path)
        config = mission.vehicle.baseline_configuration
        Rollout(mission.vehicle, _short_task(mission), kernel="vector").run([config, config])


def main(argv=None):
    """Compile both kernel sets; ``--vector-only`` / ``--scalar-only`` for one of them."""
    argv = sys.argv[1:] if argv is None else argv
    t0 = time.perf_counter()
    if "--vector-only" in argv:
        vector_kernels()
        print(f"warm_kernels: vectorised rollout ready ({time.perf_counter() - t0:.1f} s)",
              flush=True)
        return 0
    if "--scalar-only" in argv:
        scalar_kernels()
        return 0
    child = None
    if (os.cpu_count() or 1) >= 2:
        child = subprocess.Popen([sys.executable, __file__, "--vector-only"])
    scalar_kernels()
    t_scalar = time.perf_counter() - t0
    if child is None:
        vector_kernels()
    elif child.wait() != 0:
        raise SystemExit("warm_kernels: compiling the vectorised rollout failed")
    print(f"warm_kernels: compiled kernels ready ({time.perf_counter() - t0:.1f} s; "
          f"scalar kernels {t_scalar:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
