<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sma_plant</name>
  <version>0.1.0</version>
  <description>
    Drivers of the SMA actuator: the simulated plant node, the DAQ driver node with its back-ends, and the replay driver. Each publishes sma_msgs/Sample and takes sma_msgs/DriveCommand.
  </description>
  <maintainer email="maintainers@sma-suite.org">SMA suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sma_msgs</exec_depend>
  <exec_depend>sma_core</exec_depend>
  <exec_depend>sma_ros</exec_depend>
  <exec_depend>launch</exec_depend>  <!-- launch/bench.launch.py -->
  <exec_depend>launch_ros</exec_depend>  <!-- launch/bench.launch.py -->
  <exec_depend>ament_index_python</exec_depend>  <!-- launch/bench.launch.py -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
