"""Launch the orientation estimator node (ROS 2 Jazzy).

    ros2 launch orientation_estimator orientation_estimator.launch.py \
        params_file:=my_params.yaml preset:=rigid_body_handheld namespace:=robot \
        imu_in:=/driver/imu

* ``params_file``: the base params file (default: the shipped one); ``preset``: a second one
  layered on it (later keys win), a path or the name of a shipped one in ``config/``
  (``rigid_body_handheld``, ``rigid_body_navigation``); ``model`` overrides both when given.
* ``use_sim_time``: empty (the default) leaves it to the params files; ``true`` / ``false``
  (any case, or 1 / 0) override them.
* ``imu_in``, ``mag_in``, ``imu_out``, ``odometry_out``: remap the node's default topic names
  (``imu/data_raw``, ``imu/mag``, ``imu/data``, ``odometry/imu``); empty keeps them.
* ``node_name``: ``imu_filter`` lets a params file written for imu_filter_madgwick apply as is.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

_TRUE, _FALSE = ('true', '1', 'yes', 'on'), ('false', '0', 'no', 'off')
_REMAPS = (('imu_in', 'imu/data_raw'), ('mag_in', 'imu/mag'), ('imu_out', 'imu/data'),
           ('odometry_out', 'odometry/imu'))


def _config_dir():
    return os.path.join(get_package_share_directory('orientation_estimator'), 'config')


def _preset_path(text):
    """Return a preset's file: a path as given, or a shipped config's name."""
    if os.sep in text or text.endswith('.yaml'):
        return text
    path = os.path.join(_config_dir(), text + '.yaml')
    if not os.path.isfile(path):
        shipped = sorted(f[:-5] for f in os.listdir(_config_dir()) if f.endswith('.yaml'))
        raise RuntimeError(f'preset {text!r} is neither a file nor one of {shipped}')
    return path


def _node(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context).strip()

    params = [arg('params_file')]
    if arg('preset'):
        params.append(_preset_path(arg('preset')))
    sim = arg('use_sim_time').lower()
    if sim:
        if sim not in _TRUE + _FALSE:
            raise RuntimeError(f'use_sim_time:={sim!r}: expected true or false')
        params.append({'use_sim_time': sim in _TRUE})
    if arg('model'):
        params.append({'model': arg('model')})
    remaps = [(topic, arg(name)) for name, topic in _REMAPS if arg(name)]
    return [Node(
        package='orientation_estimator',
        executable='orientation_estimator_node',
        name=arg('node_name'),
        namespace=arg('namespace'),
        output='screen',
        parameters=params,
        remappings=remaps,
    )]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(_config_dir(),
                                                         'orientation_estimator.yaml'),
                              description='ROS params file for the estimator'),
        DeclareLaunchArgument('preset', default_value='',
                              description='a second params file layered on params_file (a '
                              'path, or a shipped config name such as rigid_body_handheld)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its topics'),
        DeclareLaunchArgument('node_name', default_value='orientation_estimator',
                              description='node name (imu_filter: imu_filter_madgwick files '
                              'apply)'),
        DeclareLaunchArgument('use_sim_time', default_value='',
                              description='true: use /clock (bag playback); empty: as the '
                              'params files say'),
        DeclareLaunchArgument('model', default_value='',
                              description='orientation | orientation_rate | rigid_body; '
                              'empty: the params files decide'),
        *[DeclareLaunchArgument(name, default_value='',
                                description=f'remap {topic} to this topic; empty: keep it')
          for name, topic in _REMAPS],
        OpaqueFunction(function=_node),
    ])
