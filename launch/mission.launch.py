"""Launch the whole mission: ``ros2 launch auv_reconfig mission.launch.py``.

For a real ROS 2 Jazzy install. The node list, their order, which may be
respawned and every parameter override come from ``auv_reconfig.app.suite``,
the same description ``auv-reconfig mission`` (``auv_reconfig/app/mission.py``)
runs, so the two cannot drift. Set the DDS isolation (ROS_AUTOMATIC_DISCOVERY_RANGE,
ROS_DOMAIN_ID) in the shell.

Arguments: ``mission`` (mission YAML); ``plan`` (the mission plan ``auv-reconfig
plan`` writes; default: the mission's own); ``tasks`` (fly only the first N
tasks, 0 = all: ``tasks:=1`` tries the suite in about a minute); ``vehicle``
(vehicle YAML, default: the one the mission names, so every node simulates the
same vehicle; another vehicle needs its own plan);
``namespace`` (the vehicle's namespace, default ``auv``: two launches with two
namespaces and ``namespaced_clock:=true`` fly two vehicles on one domain, each
on its own ``/<namespace>/clock``); ``use_sim_time`` (default true: every node but
the simulator, which owns /clock, runs on sim time); ``real_time_factor``;
``control_rate_hz`` (the simulator's dt is its inverse); ``record`` (start the
recorder); ``output_dir`` (the run's folder: bag, results, loop statistics;
default ``runs/<UTC time>`` under the launching shell's directory, printed at
start); ``live`` (``true``: the live view, a Foxglove WebSocket server on
``127.0.0.1:<live_port>``, default 8765, relaying the suite's topics: open
Foxglove or Lichtblick on ws://localhost:8765); ``composed`` (``true``: simulator,
controller, allocator and supervisor in one process, the ``loop`` executable, as
``auv-reconfig mission --composed``: the same nodes and topics for about half the
loop's CPU).

When the supervisor exits the launch shuts down, and ``ros2 launch`` exits with
the mission's verdict: 0 complete, 3 degraded (every task flown, one above its
tolerance), 1 failed or refused (aborted, a task failed, a bad input or plan). The
nodes get the suite's Fast DDS profile (``config/fastdds.xml``) unless the shell
names a profile file.
"""

import atexit
import os
import sys
from datetime import UTC, datetime

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from auv_reconfig.app import suite
from auv_reconfig.core import defaults
from auv_reconfig.graph import names

TRUE = ('1', 'true', 'yes', 'on')


DEGRADED = 3  # the supervisor's exit status for a mission flown whole but degraded
_CLAIMS = []  # the open claim files of this launch (suite.claim)


class MissionFailed(RuntimeError):
    """The supervisor ended with an error: the launch ends non-zero."""


def _exit_degraded():
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(DEGRADED)


def supervisor_exit(event, context):
    """On the supervisor's exit: shut down with its verdict as the launch's exit status.

    A failure raises (launch returns 1). Degraded: the launch shuts down in order and,
    once ``ros2 launch`` has stopped every process and is exiting, ends with status 3
    (launch itself returns only 0 or 1).
    """
    code = event.returncode
    if code == DEGRADED:
        atexit.register(_exit_degraded)
        return [LogInfo(msg='auv_reconfig: mission degraded (see the supervisor log); '
                        'exit status 3'),
                EmitEvent(event=Shutdown(reason='mission degraded'))]
    if code:
        raise MissionFailed(f'supervisor exited with status {code}: the mission did not '
                            'complete (see its log)')
    return [EmitEvent(event=Shutdown(reason='mission complete'))]


def _composed(share, config, output, namespace, clock, sim_time, overrides):
    """The loop executable: its four nodes' parameter files, each keyed by node name."""
    params = os.path.join(output, 'params')
    os.makedirs(params, exist_ok=True)
    files = []
    for name in names.LOOP_MEMBERS:
        values = {**overrides[name], 'use_sim_time': sim_time and suite.spec(name).sim_time}
        files += [os.path.join(config, f'{name}.yaml'),
                  str(suite.write_params(os.path.join(params, f'{name}.yaml'), name, values))]
    return Node(package=suite.PACKAGE, executable=names.LOOP, namespace=namespace,
                output='screen', respawn=False,
                remappings=[names.NAMESPACED_CLOCK] if clock else [],
                additional_env=suite.dds_environment(share, os.environ), parameters=files)


def _nodes(context):
    share = get_package_share_directory(suite.PACKAGE)
    config = os.path.join(share, 'config')
    mission = os.path.abspath(LaunchConfiguration('mission').perform(context))
    vehicle = LaunchConfiguration('vehicle').perform(context) or None
    plan = LaunchConfiguration('plan').perform(context)
    tasks = int(LaunchConfiguration('tasks').perform(context) or 0)
    namespace = LaunchConfiguration('namespace').perform(context).strip('/')
    sim_time = LaunchConfiguration('use_sim_time').perform(context).lower() in TRUE
    rtf = float(LaunchConfiguration('real_time_factor').perform(context))
    rate = float(LaunchConfiguration('control_rate_hz').perform(context))
    record = LaunchConfiguration('record').perform(context).lower() in TRUE
    clock = LaunchConfiguration('namespaced_clock').perform(context).lower() in TRUE
    live = LaunchConfiguration('live').perform(context).lower() in TRUE
    composed = LaunchConfiguration('composed').perform(context).lower() in TRUE
    live_port = int(LaunchConfiguration('live_port').perform(context) or suite.LIVE_PORT)
    output = LaunchConfiguration('output_dir').perform(context) or os.path.join(
        'runs', datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ'))
    output = os.path.abspath(output)
    from auv_reconfig.core.mission import load_mission  # numerics: only when launching
    from auv_reconfig.core.plan import default_plan_path, load_plan

    m = load_mission(mission, vehicle_path=vehicle)
    vehicle = os.path.abspath(m.vehicle_path)
    plan = os.path.abspath(plan) if plan else str(default_plan_path(m))
    flown = load_plan(plan, m)  # another mission's, vehicle's or budget's: one line, no node
    departure = flown.configuration(m.tasks[0].name)
    # The names of this vehicle on this machine, held while the launch runs: a second launch
    # (or auv-reconfig mission) on the same domain, namespace or clock stops here, before
    # any node of it starts.
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    _CLAIMS.extend(suite.claim(domain, namespace, f'/{namespace}/clock' if clock else
                               names.CLOCK))
    overrides = suite.overrides(mission, vehicle, rate, rtf, output, record=record,
                                task_count=tasks, base=departure,
                                current=m.tasks[0].current, plan_file=plan,
                                live_port=live_port,
                                departure=str(suite.departure_file(output, m.vehicle,
                                                                   departure)))
    if composed and record:  # the loop's per-step topics reach the recorder in its batches
        overrides[names.RECORDER]['batched'] = True
    actions = [LogInfo(msg=f'auv_reconfig: namespace /{namespace}, run folder {output}')]
    supervisor = None
    for spec in suite.SUITE:
        if (spec.name == names.RECORDER and not record) or (spec.on_request and not (
                spec.name == names.LIVE and live)):
            continue
        if composed and spec.name in names.LOOP_MEMBERS:
            if spec.name == names.LOOP_MEMBERS[0]:  # the four in one process, in their place
                supervisor = _composed(share, config, output, namespace, clock, sim_time,
                                       overrides)
                actions.append(supervisor)
            continue
        node = Node(package=suite.PACKAGE, executable=spec.name, name=spec.name,
                    namespace=namespace, output='screen', respawn=spec.respawn,
                    remappings=[names.NAMESPACED_CLOCK] if clock else [],
                    respawn_delay=suite.RESPAWN_DELAYS[0],
                    additional_env=suite.dds_environment(share, os.environ),
                    parameters=[os.path.join(config, f'{spec.name}.yaml'),
                                overrides[spec.name],
                                {'use_sim_time': sim_time and spec.sim_time}])
        actions.append(node)
        if spec.name == names.SUPERVISOR:
            supervisor = node
    actions.append(RegisterEventHandler(OnProcessExit(target_action=supervisor,
                                                      on_exit=supervisor_exit)))
    return actions


def generate_launch_description():
    """One vehicle's suite: recorder, optimizer, simulator, controller, allocator, supervisor."""
    share = get_package_share_directory(suite.PACKAGE)
    return LaunchDescription([
        DeclareLaunchArgument('mission', default_value=os.path.join(share, defaults.MISSION),
                              description='mission YAML'),
        DeclareLaunchArgument('plan', default_value='',
                              description="the mission plan ('' = the mission's own)"),
        DeclareLaunchArgument('tasks', default_value='0',
                              description='fly only the first N tasks (0 = all)'),
        DeclareLaunchArgument('vehicle', default_value='',
                              description="vehicle YAML ('' = the mission's vehicle)"),
        DeclareLaunchArgument('namespace', default_value=names.DEFAULT_NAMESPACE,
                              description="the vehicle's namespace"),
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description='every node but the simulator on /clock'),
        DeclareLaunchArgument('real_time_factor', default_value=str(defaults.REAL_TIME_FACTOR),
                              description='sim s per wall s at most (0 = unlimited)'),
        DeclareLaunchArgument('control_rate_hz', default_value=str(defaults.CONTROL_RATE_HZ),
                              description='control and simulation rate, Hz'),
        DeclareLaunchArgument('record', default_value='true',
                              description='record the run with the recorder node'),
        DeclareLaunchArgument('namespaced_clock', default_value='false',
                              description='run on /<namespace>/clock instead of /clock'),
        DeclareLaunchArgument('output_dir', default_value='',
                              description="the run's folder ('' = runs/<UTC time>)"),
        DeclareLaunchArgument('live', default_value='false',
                              description='serve the topics to Foxglove on ws://localhost'),
        DeclareLaunchArgument('live_port', default_value=str(suite.LIVE_PORT),
                              description='TCP port of the live view (bound to 127.0.0.1)'),
        DeclareLaunchArgument('composed', default_value='false',
                              description='the loop\'s four nodes in one process (the loop '
                              'executable): about half the loop\'s CPU'),
        OpaqueFunction(function=_nodes),
    ])
