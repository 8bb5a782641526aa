# Parameters of sma_control/controller and their defaults (their descriptions, ranges and
# checks: sma_control/parameters.py). Any node name, any namespace:
#   ros2 run sma_control controller --ros-args --params-file $(ros2 pkg prefix sma_control)/share/sma_control/config/controller.yaml
/**:
  ros__parameters:
    law: smc
    mode: position
    rig: ''
    position.fl.K1: 90.0
    position.fl.K2: 2700.0
    position.fl.K3: 27000.0
    position.smc.lambda: 30.0
    position.smc.k_sm: 2000.0
    position.smc.phi: 0.03490658503988659
    torque.fl.K1: 50.0
    torque.smc.k_sm: 0.1
    torque.smc.phi: 0.0025
    rate_hz: 500.0
    differentiator_hz: 25.0
    deadband: 0.6
    stale_periods: 25.0
    reference.kind: constant
    reference.amplitude: 0.0
    reference.frequency: 0.5
    reference.offset: 0.0
    reference.start: 0.0
    reference.frequency_end: 2.0
    reference.sweep_duration: 20.0
    reference.topic: sma/reference
    trigger: sample
    executor: events
    fifo_priority: 0
    lock_memory: false
