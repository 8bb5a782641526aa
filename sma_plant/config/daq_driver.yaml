# Parameters of sma_plant/daq_driver and their defaults (their descriptions, ranges and
# checks: sma_plant/parameters.py). Any node name, any namespace:
#   ros2 run sma_plant daq_driver --ros-args --params-file $(ros2 pkg prefix sma_plant)/share/sma_plant/config/daq_driver.yaml
/**:
  ros__parameters:
    channel_map: ''
    device: ''
    rig: ''
    rate_hz: 500.0
    command_timeout: 0.1
    temperature_limit: 130.0
    temperature_hysteresis: 10.0
    recovery_samples: 50
    reconnect_after: 0.5
    max_latency: 0.1
    stale_after: 0.01
    backoff_initial: 0.05
    backoff_max: 2.0
    realtime_priority: 0
    publish_mirrors: true
    diagnostics_period: 1.0
    autostart: false
