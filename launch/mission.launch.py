"""Launch the whole mission: ``ros2 launch auv_reconfig mission.launch.py``.

For a real ROS 2 Jazzy install. It starts the same executables with the same
parameter files as the bring-up of this repository (``auv-reconfig mission``,
``auv_reconfig/app/mission.py``); a test parses both and checks they agree. Set the
DDS isolation (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_DOMAIN_ID) in the shell.
When the supervisor exits (mission over) the launch shuts down.

Arguments: ``mission`` (mission YAML); ``vehicle`` (vehicle YAML, default: the
one the mission names, so every node simulates the same vehicle);
``real_time_factor``; ``control_rate_hz`` (the simulator's dt is its inverse);
``record`` (start the recorder, which writes runs/<UTC time>/bag with the
mission and vehicle files inside).
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    share = get_package_share_directory('auv_reconfig')
    config = os.path.join(share, 'config')
    mission = os.path.abspath(LaunchConfiguration('mission').perform(context))
    vehicle = LaunchConfiguration('vehicle').perform(context)
    if not vehicle:
        with open(mission, encoding='utf-8') as f:
            vehicle = os.path.join(os.path.dirname(mission), yaml.safe_load(f)['vehicle'])
    rtf = float(LaunchConfiguration('real_time_factor').perform(context))
    rate = float(LaunchConfiguration('control_rate_hz').perform(context))
    record = LaunchConfiguration('record').perform(context).lower() in ('1', 'true', 'yes')

    def node(name, overrides):
        return Node(package='auv_reconfig', executable=name, name=name, output='screen',
                    namespace='auv',
                    parameters=[os.path.join(config, f'{name}.yaml'), overrides])

    supervisor = node('supervisor', {'mission_file': mission, 'control_rate_hz': rate})
    actions = [
        node('optimizer', {'vehicle_file': vehicle}),
        node('simulator', {'vehicle_file': vehicle, 'mission_file': mission, 'dt': 1.0 / rate,
                           'real_time_factor': rtf}),
        node('controller', {'vehicle_file': vehicle}),
        node('allocator', {'vehicle_file': vehicle}),
        supervisor,
        RegisterEventHandler(OnProcessExit(target_action=supervisor, on_exit=[
            EmitEvent(event=Shutdown(reason='mission over'))])),
    ]
    if record:
        actions.insert(0, node('recorder', {'mission_file': mission, 'vehicle_file': vehicle}))
    return actions


def generate_launch_description():
    """Recorder, optimizer, simulator, controller, allocator and supervisor processes."""
    share = get_package_share_directory('auv_reconfig')
    return LaunchDescription([
        DeclareLaunchArgument('mission', default_value=os.path.join(
            share, 'config', 'missions', 'tidal_turbine.yaml'), description='mission YAML'),
        DeclareLaunchArgument('vehicle', default_value='',
                              description="vehicle YAML ('' = the mission's vehicle)"),
        DeclareLaunchArgument('real_time_factor', default_value='5.0',
                              description='sim s per wall s at most (0 = unlimited)'),
        DeclareLaunchArgument('control_rate_hz', default_value='50.0',
                              description='control and simulation rate, Hz'),
        DeclareLaunchArgument('record', default_value='true',
                              description='record the run with the recorder node'),
        OpaqueFunction(function=_nodes),
    ])
