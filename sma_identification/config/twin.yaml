# Parameters of sma_identification/twin and their defaults (their descriptions, ranges and
# checks: sma_identification/parameters.py). Any node name, any namespace:
#   ros2 run sma_identification twin --ros-args --params-file $(ros2 pkg prefix sma_identification)/share/sma_identification/config/twin.yaml
/**:
  ros__parameters:
    model: ''
    rung: -1
    rig: ''
    window: 5000
    batch_period: 0.01
    standard_messages: true
    diagnostics_period: 1.0
