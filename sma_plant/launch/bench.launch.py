"""The bench: one driver (simulated plant, DAQ, or replay) and, optionally, the controller.

Needs a full ROS 2 Jazzy install (the ``launch`` and ``launch_ros`` packages;
the PyPI wheels this workspace builds with have neither)::

    ros2 launch sma_plant bench.launch.py driver:=sim
    ros2 launch sma_plant bench.launch.py driver:=daq channel_map:=/path/to/my_bench.yaml
    ros2 launch sma_plant bench.launch.py driver:=replay record:=run.csv controller:=false

Switching drivers is the one argument ``driver``; every other node is the same.
The DAQ driver is a lifecycle node; here it configures and activates itself
(``autostart:=true``). To drive its lifecycle by hand instead, pass
``autostart:=false`` and use ``ros2 lifecycle set /daq_driver configure`` /
``activate`` (docs/daq.md).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: driver argument -> executable of sma_plant.
DRIVERS = {'sim': 'plant', 'daq': 'daq_driver', 'replay': 'replay'}


def _nodes(context):
    driver = LaunchConfiguration('driver').perform(context)
    if driver not in DRIVERS:
        raise RuntimeError(f"driver:={driver!r} is not one of {', '.join(DRIVERS)}")
    rig = LaunchConfiguration('rig').perform(context)
    params = {'rig': rig}
    if driver == 'daq':
        params.update(channel_map=LaunchConfiguration('channel_map').perform(context),
                      device=LaunchConfiguration('device').perform(context),
                      autostart=LaunchConfiguration('autostart').perform(context) == 'true')
    elif driver == 'replay':
        params.update(record=LaunchConfiguration('record').perform(context))
    nodes = [Node(package='sma_plant', executable=DRIVERS[driver], name=DRIVERS[driver],
                  output='screen', parameters=[params])]
    if LaunchConfiguration('controller').perform(context) == 'true':
        nodes.append(Node(package='sma_control', executable='controller', name='controller',
                          output='screen', parameters=[{'rig': rig}]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('driver', default_value='sim', choices=list(DRIVERS),
                              description='sim: simulated plant; daq: real DAQ; replay: a record'),
        DeclareLaunchArgument('rig', default_value='', description='rig YAML ("" = defaults)'),
        DeclareLaunchArgument('channel_map', default_value='adam6024',
                              description='driver:=daq: channel-map YAML or a shipped name'),
        DeclareLaunchArgument('device', default_value='',
                              description='driver:=daq: device address override'),
        DeclareLaunchArgument('autostart', default_value='true', choices=['true', 'false'],
                              description='driver:=daq: configure and activate at start'),
        DeclareLaunchArgument('record', default_value='',
                              description='driver:=replay: CSV file or bag directory'),
        DeclareLaunchArgument('controller', default_value='true', choices=['true', 'false'],
                              description='also start sma_control/controller'),
        OpaqueFunction(function=_nodes),
    ])
