# Parameters of sma_plant/plant and their defaults (their descriptions, ranges and
# checks: sma_plant/parameters.py). Any node name, any namespace:
#   ros2 run sma_plant plant --ros-args --params-file $(ros2 pkg prefix sma_plant)/share/sma_plant/config/plant.yaml
/**:
  ros__parameters:
    rig: torque
    noise: true
    seed: 0
    load_cell: true
    rate_hz: 500.0
    dt_max: 0.001
    command_timeout: 0.1
    temperature_limit: 130.0
    temperature_hysteresis: 10.0
    initial_angle: 0.0
    real_time: true
    time_scale: 0.0
    lockstep: true
    lockstep_readers: 1
    lockstep_timeout: 1.0
    publish_mirrors: true
    fifo_priority: 0
    lock_memory: false
    diagnostics_period: 1.0
