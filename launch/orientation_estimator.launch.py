"""Launch the orientation estimator node with a params file (ROS 2 Jazzy).

    ros2 launch orientation_estimator orientation_estimator.launch.py \
        params_file:=/path/to/params.yaml namespace:=imu model:=rigid_body

``model`` (orientation | orientation_rate | rigid_body) overrides the params file's when given;
empty keeps the file's. Remap the topics with the usual remappings, e.g. imu/data_raw → your
driver's topic.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _node(context):
    params = [LaunchConfiguration('params_file').perform(context),
              {'use_sim_time': LaunchConfiguration('use_sim_time').perform(context) == 'true'}]
    model = LaunchConfiguration('model').perform(context)
    if model:
        params.append({'model': model})
    return [Node(
        package='orientation_estimator',
        executable='orientation_estimator_node',
        name='orientation_estimator',
        namespace=LaunchConfiguration('namespace'),
        output='screen',
        parameters=params,
    )]


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('orientation_estimator'),
                                  'config', 'orientation_estimator.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS params file for the estimator'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its topics'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock (bag playback)'),
        DeclareLaunchArgument('model', default_value='',
                              description='orientation | orientation_rate | rigid_body; '
                              'empty: the params file decides'),
        OpaqueFunction(function=_node),
    ])
