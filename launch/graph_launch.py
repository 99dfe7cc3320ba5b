"""Shared body of the graph launch files: `feature_localizer.graphs` as launch_ros nodes."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from feature_localizer.graphs import graph_nodes, parameter_file


def graph_launch_description(graph):
    """Return the launch description of ``graph`` on the ``dataset`` launch argument."""
    share = get_package_share_directory('feature_localizer')

    def nodes(context):
        dataset = LaunchConfiguration('dataset').perform(context)
        params_file = LaunchConfiguration('params_file').perform(context)
        separate = LaunchConfiguration('undistort_node').perform(context)
        paced = LaunchConfiguration('paced').perform(context)
        return [Node(package='feature_localizer', executable=spec.executable,
                     name=spec.executable, parameters=[params_file, spec.parameters],
                     remappings=spec.remappings, output='screen')
                for spec in graph_nodes(graph, dataset,
                                        False if separate.lower() == 'true' else None,
                                        paced.lower() == 'true')]

    return LaunchDescription([
        DeclareLaunchArgument('dataset', description='dataset folder (bag, camchain.yaml, '
                                                     'map.png, map_pose.yaml, mocap.yaml)'),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, parameter_file(graph)),
                              description='node parameters'),
        DeclareLaunchArgument('undistort_node', default_value='false',
                              description='true: undistort in image_undistort_node, as the '
                                          'thesis (default: in the localizing node)'),
        DeclareLaunchArgument('paced', default_value='false',
                              description="true: replay the frames as fast as the localizing "
                                          "node takes them, not at the camera's rate"),
        OpaqueFunction(function=nodes),
    ])
