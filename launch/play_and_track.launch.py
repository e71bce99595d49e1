"""Play a dataset bag and track it: ros2 launch hmmapf_ros play_and_track.launch.py bag:=DIR

Arguments: bag (required), rate (playback speed), params_file (the tracker's), init_mode
(auto, or ground_truth from the bag's /ground_truth/joint_states). The tracker follows the
player's /clock (use_sim_time), and the player waits for the tracker's image subscriptions.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('bag', description='Dataset bag directory (or .mcap file)'),
        DeclareLaunchArgument('rate', default_value='1.0', description='Playback speed'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([FindPackageShare('hmmapf_ros'), 'config',
                                                'tracker.yaml']),
            description='Parameters file of the tracker'),
        DeclareLaunchArgument('init_mode', default_value='auto',
                              description="auto, or ground_truth from the bag"),
        Node(package='hmmapf_ros', executable='tracker', name='hmmapf_tracker',
             output='screen',
             parameters=[LaunchConfiguration('params_file'),
                         {'use_sim_time': True,
                          'init_mode': ParameterValue(LaunchConfiguration('init_mode'),
                                                      value_type=str)}]),
        Node(package='hmmapf_ros', executable='player', name='player', output='screen',
             parameters=[{'bag': ParameterValue(LaunchConfiguration('bag'), value_type=str),
                          'rate': ParameterValue(LaunchConfiguration('rate'), value_type=float),
                          'publish_clock': True,
                          'wait_for_subscribers_s': 10.0}]),
    ])
