"""Launch the tracker: ros2 launch hmmapf_ros tracker.launch.py [namespace:=left] ...

Arguments (hmmapf_ros.ros.launch_plan.TRACKER_ARGUMENTS): namespace (every topic moves with
it), params_file (default the installed config/tracker.yaml), use_sim_time (true when a player
publishes /clock), calibration_file (a rig YAML; empty: TF or the cameras' camera_pose topics),
world_frame, cameras (e.g. cam0,cam1), frame_prefix (default the namespace), rviz (start rviz2),
robot_state_publisher (start one with the tracker's URDF, remapped to hmmapf/joint_states; the
tracker then sends no /tf of its own), autostart (false: the tracker, a lifecycle node, waits
unconfigured for change_state). An argument left empty keeps the params file's value. The
tracker offers ~/reset (std_srvs/Trigger) and reads ~/initial_pose (sensor_msgs/JointState).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction

from hmmapf_ros.ros.launch_plan import launch_actions, tracker_plan, TRACKER_ARGUMENTS


def _nodes(context):
    return launch_actions(tracker_plan(
        {a.name: context.launch_configurations.get(a.name, a.default)
         for a in TRACKER_ARGUMENTS}))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
        for a in TRACKER_ARGUMENTS] + [OpaqueFunction(function=_nodes)])
