"""Start position_rotation_transform_node with the installed example configuration.

For full ROS 2 installs: ``ros2 launch feature_localizer position_rotation_transform.launch.py
transform_file:=/path/to/mocap.yaml``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the launch description of the pose transform graph."""
    share = get_package_share_directory('feature_localizer')
    return LaunchDescription([
        DeclareLaunchArgument(
            'transform_file', default_value=os.path.join(share, 'config', 'mocap.yaml'),
            description='yaml with T_world_mocap [and T_body_cam], or R and t'),
        Node(
            package='feature_localizer',
            executable='position_rotation_transform_node',
            parameters=[
                os.path.join(share, 'config', 'position_rotation_transform.yaml'),
                {'transform_file': LaunchConfiguration('transform_file')},
            ],
            output='screen',
        ),
    ])
