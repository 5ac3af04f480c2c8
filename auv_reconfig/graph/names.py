"""Names and types of the suite's nodes, topics and services: the one place they are spelled.

Importable without rclpy (the recorder's defaults, the report and the tests read
it too). Topic names are relative, so a namespace moves a whole vehicle's suite:
``ros2 run auv_reconfig simulator --ros-args -r __ns:=/auv2`` publishes
``/auv2/odom``. Services are node-private (``~/reconfigure`` is
``/auv2/optimizer/reconfigure``), and a node reaches a peer's service through
the peer's node name, which is a parameter. Two names stay absolute by ROS
convention: ``/clock`` (one sim clock per ROS graph; see ``/clock`` below) and
``/diagnostics`` (what diagnostic aggregators listen to).
"""

import importlib.util

# Node names (= executable names = module names under auv_reconfig.nodes).
SIMULATOR = 'simulator'
CONTROLLER = 'controller'
ALLOCATOR = 'allocator'
SUPERVISOR = 'supervisor'
OPTIMIZER = 'optimizer'
RECORDER = 'recorder'
REPLAY = 'replay'
LIVE = 'live'  # the live view's Foxglove WebSocket server (started with --live / live:=true)
NODES = (OPTIMIZER, SIMULATOR, CONTROLLER, ALLOCATOR, SUPERVISOR)
# The executable that runs the lockstep loop's nodes composed in one process (each keeps
# its node name, parameters, topics and services).
LOOP = 'loop'
LOOP_MEMBERS = (SIMULATOR, CONTROLLER, ALLOCATOR, SUPERVISOR)
DEFAULT_NAMESPACE = 'auv'  # what the bring-up and the launch file use unless told

# Absolute by convention.
CLOCK = '/clock'
# Two vehicles with a simulator each on one domain would publish two /clock streams:
# this remapping (``-r /clock:=clock``) gives each vehicle its own ``/<namespace>/clock``.
NAMESPACED_CLOCK = (CLOCK, 'clock')
DIAGNOSTICS = '/diagnostics'
# The transform tree, where tf2_msgs is importable (every ROS 2 install; not every wheel set).
TF = '/tf'
TF_AVAILABLE = importlib.util.find_spec('tf2_msgs') is not None

# Relative suite topics.
ODOM = 'odom'
THRUSTER_STATE = 'thruster_state'
THRUSTER_COMMAND = 'thruster_command'
THRUSTER_SETPOINT = 'thruster_setpoint'
WRENCH_DESIRED = 'wrench_desired'
WRENCH_ACHIEVED = 'wrench_achieved'
ALLOCATION_SATURATED = 'allocation_saturated'
CONTROL_INTEGRAL = 'control_integral'
REFERENCE = 'reference'
MISSION_STATUS = 'mission_status'
RECONFIGURATION = 'reconfiguration'
FAULTS = 'faults'
RECORDER_STATUS = 'recorder_status'
PROGRESS = 'progress'
OPTIMIZER_PROGRESS = f'{OPTIMIZER}/{PROGRESS}'  # the optimizer's ~/progress
VISUALIZATION = 'visualization'  # markers: the simulator's vehicle, the supervisor's mission

# Node-private services (``~/<name>``) and how a peer reaches them.
RECONFIGURE = 'reconfigure'
CANCEL = 'cancel'
RESET = 'reset'
INJECT_FAULT = 'inject_fault'


def private(node, name):
    """Relative name of node ``node``'s private ``~/name`` (e.g. ``optimizer/reconfigure``)."""
    return f'{node}/{name}'


def private_topic(name):
    """The ``~/name`` form a node uses for its own private topic or service."""
    return f'~/{name}'


# Every topic the suite publishes, with its type: what the recorder records by default.
TOPIC_TYPES = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    ODOM: 'nav_msgs/msg/Odometry',
    THRUSTER_STATE: 'sensor_msgs/msg/JointState',
    THRUSTER_COMMAND: 'sensor_msgs/msg/JointState',
    THRUSTER_SETPOINT: 'sensor_msgs/msg/JointState',
    WRENCH_DESIRED: 'geometry_msgs/msg/WrenchStamped',
    WRENCH_ACHIEVED: 'geometry_msgs/msg/WrenchStamped',
    ALLOCATION_SATURATED: 'std_msgs/msg/Bool',
    CONTROL_INTEGRAL: 'geometry_msgs/msg/AccelStamped',
    REFERENCE: 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    MISSION_STATUS: 'auv_reconfig_interfaces/msg/MissionStatus',
    RECONFIGURATION: 'auv_reconfig_interfaces/msg/ReconfigurationEvent',
    FAULTS: 'auv_reconfig_interfaces/msg/FaultEvent',
    OPTIMIZER_PROGRESS: 'auv_reconfig_interfaces/msg/OptimizerProgress',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    VISUALIZATION: 'visualization_msgs/msg/MarkerArray',
    **({TF: 'tf2_msgs/msg/TFMessage'} if TF_AVAILABLE else {}),
}


# Who publishes what. The loop's nodes (simulator, controller, allocator, supervisor)
# are always there, so the mission starts only once the recorder matched all of these.
PUBLISHERS = {
    SIMULATOR: (CLOCK, ODOM, THRUSTER_STATE, FAULTS, VISUALIZATION, *((TF,) if TF_AVAILABLE
                                                                    else ())),
    CONTROLLER: (WRENCH_DESIRED, CONTROL_INTEGRAL),
    ALLOCATOR: (THRUSTER_COMMAND, WRENCH_ACHIEVED, ALLOCATION_SATURATED, FAULTS, DIAGNOSTICS),
    SUPERVISOR: (REFERENCE, MISSION_STATUS, RECONFIGURATION, THRUSTER_SETPOINT, VISUALIZATION),
    OPTIMIZER: (OPTIMIZER_PROGRESS,),
}
LOOP_NODES = (SIMULATOR, CONTROLLER, ALLOCATOR, SUPERVISOR)
# What the loop's nodes, composed in one process (LOOP), hand each other within it
# (``ros.intraprocess``): every topic one of them publishes and another takes.
INTRA_PROCESS = (CLOCK, ODOM, THRUSTER_STATE, THRUSTER_COMMAND, THRUSTER_SETPOINT,
                 WRENCH_DESIRED, CONTROL_INTEGRAL, REFERENCE, MISSION_STATUS)
# What the composed loop sends a batched recorder (``ros.intraprocess``, the recorder's
# ``batched``) in one RecordBatch message on RECORD_BATCH in place of one message per
# topic: the topics its nodes publish at every control step (nine messages per step).
# Shared absolute topics (/tf, /diagnostics) and the low-rate ones stay direct.
RECORD_BATCHED = (CLOCK, ODOM, THRUSTER_STATE, WRENCH_DESIRED, CONTROL_INTEGRAL,
                  THRUSTER_COMMAND, WRENCH_ACHIEVED, ALLOCATION_SATURATED, REFERENCE)
RECORD_BATCH = 'record_batch'


def topic_entries():
    """The recorder's ``topics`` entries: ``'<name>:<pkg/msg/Type>'`` per suite topic."""
    return [f'{name}:{type_name}' for name, type_name in TOPIC_TYPES.items()]


def resolve(name, namespace):
    """Fully qualified name of relative ``name`` in ``namespace`` (absolute names unchanged)."""
    if name.startswith('/'):
        return name
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{ns}/{name}'
