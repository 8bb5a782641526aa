"""The bench: one driver (simulated plant, DAQ, or replay), the controller, and the recorder.

Needs a full ROS 2 Jazzy install (the ``launch`` and ``launch_ros`` packages;
the PyPI wheels this workspace builds with have neither)::

    ros2 launch sma_plant bench.launch.py
    ros2 launch sma_plant bench.launch.py namespace:=left recorder:=true
    ros2 launch sma_plant bench.launch.py driver:=daq channel_map:=/path/to/my_bench.yaml rig:=mine.yaml
    ros2 launch sma_plant bench.launch.py driver:=replay record:=run.csv controller:=false

Switching drivers is the one argument ``driver``; every other node is the same.
``namespace`` puts every node under it (their topics are relative: ``/left/sma/sample``);
``rig`` is the driver's (the controller takes the rig the driver announces);
``use_sim_time:=true`` runs the plant faster than real time as the clock (``real_time:=false``)
and the other nodes on it. The DAQ driver is a lifecycle node; here it configures and
activates itself (``autostart:=true``); ``autostart:=false`` leaves that to
``ros2 lifecycle set`` (docs/daq.md). Each node's shipped parameter file
(``share/<package>/config/<node>.yaml``) is loaded first, these arguments over it.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

#: driver argument -> executable of sma_plant.
DRIVERS = {'sim': 'plant', 'daq': 'daq_driver', 'replay': 'replay'}


def _config(package, node):
    return os.path.join(get_package_share_directory(package), 'config', f'{node}.yaml')


def _nodes(context):
    arg = {name: LaunchConfiguration(name).perform(context) for name in (
        'driver', 'namespace', 'use_sim_time', 'rig', 'channel_map', 'device', 'autostart',
        'record', 'controller', 'recorder', 'bag_path')}
    driver = arg['driver']
    if driver not in DRIVERS:
        raise RuntimeError(f"driver:={driver!r} is not one of {', '.join(DRIVERS)}")
    sim_time = arg['use_sim_time'] == 'true'
    params = {}
    if arg['rig']:
        params['rig'] = arg['rig']
    if driver == 'sim' and sim_time:
        params['real_time'] = False
    if driver == 'daq':
        params.update(channel_map=arg['channel_map'], device=arg['device'],
                      autostart=arg['autostart'] == 'true')
    elif driver == 'replay':
        params.update(record=arg['record'])
    exe = DRIVERS[driver]
    nodes = [Node(package='sma_plant', executable=exe, name=exe, namespace=arg['namespace'],
                  output='screen', parameters=[_config('sma_plant', exe), params])]
    clock = {'use_sim_time': sim_time and driver == 'sim'}
    if arg['controller'] == 'true':
        nodes.append(Node(package='sma_control', executable='controller', name='controller',
                          namespace=arg['namespace'], output='screen',
                          parameters=[_config('sma_control', 'controller'), clock]))
    if arg['recorder'] == 'true':
        nodes.append(Node(package='sma_identification', executable='recorder', name='recorder',
                          namespace=arg['namespace'], output='screen',
                          parameters=[_config('sma_identification', 'recorder'), clock,
                                      {'autostart': True, 'bag_path': arg['bag_path']}]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('driver', default_value='sim', choices=list(DRIVERS),
                              description='sim: simulated plant; daq: real DAQ; replay: a record'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node (e.g. left): their topics '
                                          'are relative, so the bench moves with it'),
        DeclareLaunchArgument('use_sim_time', default_value='false', choices=['true', 'false'],
                              description='driver:=sim: the plant runs faster than real time '
                                          'as the clock, the other nodes on sim time'),
        DeclareLaunchArgument('rig', default_value='',
                              description="the driver's rig: a shipped name or a YAML file "
                                          '("" = the driver\'s default)'),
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
        DeclareLaunchArgument('recorder', default_value='false', choices=['true', 'false'],
                              description='also start sma_identification/recorder, recording '
                                          'from the start'),
        DeclareLaunchArgument('bag_path', default_value='',
                              description='recorder:=true: the bag ("" = a new one in '
                                          'recordings/)'),
        OpaqueFunction(function=_nodes),
    ])
