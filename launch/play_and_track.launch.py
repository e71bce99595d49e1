"""Play a dataset bag and track it: ros2 launch hmmapf_ros play_and_track.launch.py bag:=DIR

Arguments (hmmapf_ros.ros.launch_plan.PLAY_AND_TRACK_ARGUMENTS): bag (required), rate
(playback speed), params_file (the tracker's), init_mode (auto, or ground_truth from the bag's
/ground_truth/joint_states), world_frame, cameras, frame_prefix, rviz, robot_state_publisher,
autostart (as in tracker.launch.py). The tracker follows the player's /clock (use_sim_time), the player
waits for the tracker's image subscriptions, and the launch ends when the player has played
the bag.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction

from hmmapf_ros.ros.launch_plan import launch_actions, PLAY_AND_TRACK_ARGUMENTS, \
    play_and_track_plan


def _nodes(context):
    return launch_actions(play_and_track_plan(
        {a.name: context.launch_configurations.get(a.name, a.default)
         for a in PLAY_AND_TRACK_ARGUMENTS}))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument(a.name, description=a.description) if a.default is None else
        DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
        for a in PLAY_AND_TRACK_ARGUMENTS] + [OpaqueFunction(function=_nodes)])
