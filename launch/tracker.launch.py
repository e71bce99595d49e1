"""Launch the tracker: ros2 launch hmmapf_ros tracker.launch.py [namespace:=left] ...

Arguments: namespace (every topic moves with it), params_file (default the installed
config/tracker.yaml), use_sim_time (true when a player publishes /clock), calibration_file (a
rig YAML; empty: the cameras' camera_pose topics).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the tracker and all its topics'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([FindPackageShare('hmmapf_ros'), 'config',
                                                'tracker.yaml']),
            description='Parameters file of the tracker'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Follow /clock (a bag player)'),
        DeclareLaunchArgument('calibration_file', default_value='',
                              description='Rig YAML with every camera; empty: camera_pose topics'),
        Node(package='hmmapf_ros', executable='tracker', name='hmmapf_tracker',
             namespace=LaunchConfiguration('namespace'), output='screen',
             parameters=[LaunchConfiguration('params_file'),
                         {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                         value_type=bool),
                          'calibration_file': ParameterValue(
                              LaunchConfiguration('calibration_file'), value_type=str)}]),
    ])
