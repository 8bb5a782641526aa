# Parameters of sma_identification/recorder and their defaults (their descriptions, ranges and
# checks: sma_identification/parameters.py). Any node name, any namespace:
#   ros2 run sma_identification recorder --ros-args --params-file $(ros2 pkg prefix sma_identification)/share/sma_identification/config/recorder.yaml
/**:
  ros__parameters:
    topics:
    - sma/sample
    - sma/command
    - sma/controller/state
    - sma/rig
    - /diagnostics
    output_dir: recordings
    bag_path: ''
    autostart: false
    storage: mcap
    chunk_seconds: 1.0
    queue_size: 100000
    qos_depth: 10000
    qos_reliability: auto
    qos_durability: auto
    write_csv: false
    rig_file: ''
    fit_on_stuck: refuse
    fit_on_jump: refuse
    stats_period: 5.0
