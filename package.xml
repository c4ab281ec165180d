<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asv_sampling</name>
  <version>0.1.0</version>
  <description>Informed multi-robot sampling surveys for robotic survey boats: policy-gradient planners,
    range-gated communication, kinematic and MAVLink (ArduPilot Rover) execution.</description>
  <maintainer email="maintainers@asv-sampling.org">asv_sampling maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key is a rosdep key (ros/rosdistro: rosdep/base.yaml, rosdep/python.yaml, jazzy/distribution.yaml);
       test/dependency_keys.yaml maps each import of asv_sampling/ and launch/ to its key, and
       test/test_dependencies.py keeps the three (code, this file, requirements.txt) in step. -->
  <!-- ROS 2 Jazzy packages -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- Python packages: Debian/Ubuntu packages, and pip where rosdep has no system package -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-rasterio</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-pymavlink-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
