"""The suite's defaults, in one place: what every entry point uses unless told otherwise.

The command line (``auv-reconfig ...``), the nodes' parameter tables (a bare
``ros2 run`` without a parameter file), the launch file and the file schemas read
these; ``config/<node>.yaml`` leaves them out so that they are not restated.
Paths are relative to the repository or to the installed package's share folder.
"""

MISSION = "config/missions/tidal_turbine.yaml"  # the seed paper's three-task inspection
VEHICLE = "config/vehicles/rsm.yaml"  # the RSM-like AUV
CONTROL_RATE_HZ = 50.0  # Hz: control and simulation rate of a flown mission
REAL_TIME_FACTOR = 5.0  # sim s per wall s at most, for a flown mission
POPULATION = 64  # GA population of a search
GENERATIONS = 40  # GA generations of a search
