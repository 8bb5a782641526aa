# rosdep keys the suite needs that rosdistro's rosdep/python.yaml does not define (checked
# against rosdistro at its commit of 2026-08-22): pip keys, as rosdistro writes its own
# (python3-rosbags-pip). With a system ROS, add this file as a rosdep source once:
#   echo "yaml file://$PWD/requirements/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-sma.list
#   rosdep update && rosdep install --from-paths . --ignore-src -y
# The versions are requirements/python.txt's (./sma setup installs them exactly).
python3-pysindy-pip:
  debian:
    pip:
      packages: [pysindy]
  ubuntu:
    pip:
      packages: [pysindy]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
