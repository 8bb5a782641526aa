<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sma_core</name>
  <version>0.1.0</version>
  <description>
    ROS-free core of the antagonistic shape-memory-alloy rotary actuator suite:
    rig constants, the phase law, the model and its effects, the simulator,
    the control laws, experiments, records and identification.
    It imports no ROS; the node packages wrap it.
  </description>
  <maintainer email="maintainers@sma-suite.org">SMA suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every Python library the core imports, by its rosdep key (rosdistro rosdep/python.yaml); no ROS package: the core imports none. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pymodbus</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>  <!-- the rosdep key that installs mcap, whose reader recovers a killed recorder's bag -->
  <exec_depend>python3-pysindy-pip</exec_depend>  <!-- pip key (requirements/rosdep.yaml): sparse regression of identify/discovery.py -->
  <exec_depend>python3-distributed-pip</exec_depend>  <!-- pip key (requirements/rosdep.yaml): Dask cluster of identify/parallel.py, the batch of sma-identify diagnose -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
