"""``ros2 launch lsmetro_ros cell.launch.py [graph:=...] [seed:=N] [scenario:=NAME]``.

Describes the node graph of ``config/graphs/cell.yaml`` (the file ``lsmetro launch`` reads)
for ``ros2 launch`` on a full ROS 2 install: one ``launch_ros`` Node per graph entry, with
the same executables, parameter files, inline parameters and remaps.  Where the ``launch``
packages are not installed (the wheels-only set-up) use ``lsmetro launch GRAPH.yaml``.
"""
from __future__ import annotations

from pathlib import Path

try:
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
except ImportError:  # no launch / launch_ros: this file is only a description then
    LaunchDescription = None


def _default_graph() -> str:
    try:
        from ament_index_python.packages import get_package_share_directory

        return str(Path(get_package_share_directory('lsmetro_ros')) / 'config' / 'graphs'
                   / 'cell.yaml')
    except (ImportError, LookupError, ValueError):  # no ament index: the source tree
        return str(Path(__file__).resolve().parents[1] / 'config' / 'graphs' / 'cell.yaml')


def _nodes(context, *args, **kwargs):
    from lsmetro_ros.cli.launch import load_graph

    overrides = {}
    for key in ('scenario', 'seed'):
        value = LaunchConfiguration(key).perform(context)
        if value != '':
            overrides[key] = int(value) if key == 'seed' else value
    graph = load_graph(LaunchConfiguration('graph').perform(context), overrides=overrides)
    actions = []
    for n in graph['nodes']:
        actions.append(Node(
            package='lsmetro_ros', executable=n['executable'], name=n['name'],
            parameters=[str(f) for f in n['param_files']] + ([n['params']] if n['params']
                                                             else []),
            remappings=list(n['remap'].items()), arguments=n['args'], output='screen',
            on_exit=Shutdown() if n['required'] else None))
    return actions


def generate_launch_description():
    """The ``ros2 launch`` entry point: the node graph of ``graph:=``, one process per node."""
    if LaunchDescription is None:
        raise RuntimeError('ros2 launch needs the launch and launch_ros packages; '
                           'without them run: lsmetro launch config/graphs/cell.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('graph', default_value=_default_graph(),
                              description='node graph YAML (config/graphs/)'),
        DeclareLaunchArgument('scenario', default_value='', description='scenario name'),
        DeclareLaunchArgument('seed', default_value='', description='simulation seed'),
        OpaqueFunction(function=_nodes),
    ])
