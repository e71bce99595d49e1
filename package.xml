<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hmmapf_ros</name>
  <version>0.1.0</version>
  <description>
    Markerless 3D tracking of a walking person from one or more calibrated cameras with the
    activity-guided annealed particle filter (HMM-APF) of Darby, Li and Costen (2008); standard
    annealed particle filtering as the baseline. Tracker and bag-player nodes, messages, and a
    ROS-free Python library.
  </description>
  <!-- the project team, not a person; the team has no public address yet (.invalid:
       nothing is sent there) -->
  <maintainer email="hmmapf-ros@example.invalid">The hmmapf_ros project team</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- the tracker's ~/reset service; its lifecycle (rclpy.lifecycle) -->
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- TF (/tf, /tf_static): on this machine built from ros_vendor/tf2_msgs -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosdistro's rosdep/python.yaml: pip on Ubuntu noble -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The mcap library writes and checks every bag (chunk CRCs, crash-safe flushing); rosdep
       has no key for it alone, so it comes with mcap-ros2-support (pip), which the tests also
       use to read bags back -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- launch/*.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- started by the launch files on request (robot_state_publisher:=true, rviz:=true) -->
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>

  <test_depend>ament_cmake_pytest</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- hmmlearn, the reference Baum-Welch of one test, has no rosdep key: pip install hmmlearn
       (requirements.lock pins it; the test is skipped without it) -->

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
