<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>floating_bridge_twin</name>
  <version>0.1.0</version>
  <description>Real-time digital twin of a floating (ribbon pontoon) bridge: homogeneous-matrix multi-body dynamics with hinge free play, buoyancy, added mass and a moving vehicle; warns of displacement-wave accumulation.</description>
  <maintainer email="maintainers@floating-bridge-twin.org">floating_bridge_twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- The rosdep keys of setup.py's install_requires (test/test_install.py holds them
       equal). mcap, zstandard (both come with mcap-ros2-support), rerun-sdk, foxglove-sdk,
       capytaine, dask and distributed have no rosdep key: pip install them. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
