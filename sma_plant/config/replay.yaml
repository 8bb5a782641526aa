# Parameters of sma_plant/replay and their defaults (their descriptions, ranges and
# checks: sma_plant/parameters.py). Any node name, any namespace:
#   ros2 run sma_plant replay --ros-args --params-file $(ros2 pkg prefix sma_plant)/share/sma_plant/config/replay.yaml
/**:
  ros__parameters:
    record: ''
    on_gap: refuse
    rig: ''
    speed: 1.0
    loop: false
    wait_for_subscriber: true
    exit_at_end: false
    publish_mirrors: true
