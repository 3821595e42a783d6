<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>orientation_estimator</name>
  <version>0.1.0</version>
  <description>
    Quaternion EKF orientation estimator for IMUs (gyroscope, accelerometer, magnetometer) with bias
    states, offline bag replay and a drop-in ROS 2 node for imu_filter_madgwick's topics.
  </description>
  <maintainer email="maintainers@orientation-estimator.invalid">orientation_estimator maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags has no rosdep key: install it with pip (`pip install rosbags`); see README. -->
  <!-- TF: through tf2_ros when importable, else tf2_msgs alone; the node runs (with a warning)
       without either. -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-flake8-quotes</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
