<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sma_identification</name>
  <version>0.1.0</version>
  <description>
    Recorder and identification node of the SMA actuator: records samples to bags or CSV and runs the core library's identification, publishing sma_msgs/FitSummary.
  </description>
  <maintainer email="maintainers@sma-suite.org">SMA suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sma_msgs</exec_depend>
  <exec_depend>sma_core</exec_depend>
  <exec_depend>sma_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
