# Channel map of the hardware-in-the-loop bench's Modbus server (sma-hil-bench):
# the ADAM-6024 layout plus what a fast microcontroller Modbus device can add:
# a sample counter (30), a microsecond clock (31-32, on this host's monotonic
# clock), a host-idle watchdog register (33, ms) and an over-temperature trip per
# wire (40-41, 42-43: trip and rearm codes, sma_core.daq.trip).
version: 1
device:
  backend: modbus
  host: 127.0.0.1
  port: 5020
  unit_id: 1
  timeout: 0.05
  table: holding
  identity: {register: 210, expect: 0x6024}
  sequence_register: 30
  timestamp_register: 31
  clock: host_monotonic
  watchdog_register: 33
  watchdog: 0.1
  merge_gap: 30             # the bench answers for every register: one read per sample
# The calibrations reproduce the simulated plant's sensor chain (sma_core.sensors
# defaults: 16-bit pot and load cell, thermocouples read in 0.1 degC), so a loop on
# the bench and on the plant see the same resolution.
inputs:
  theta:
    register: 0
    calibration: {gain: 9.587379924285257e-05, offset: -3.141592653589793}
    limits: [-3.14, 3.14]
    stuck_after: 250
    status_register: 20
  torque:
    register: 1
    calibration: {gain: 1.52587890625e-06, offset: -0.05}
    limits: [-0.05, 0.05]
    stuck_after: 250
    status_register: 21
  temperature_a:
    register: 2
    calibration: {gain: 0.1, offset: -50.0}   # 0.1 degC per code, as the simulated plant's
    limits: [-45.0, 245.0]
    stuck_after: 250
    status_register: 22
    trip_register: 40
  temperature_b:
    register: 3
    calibration: {gain: 0.1, offset: -50.0}   # 0.1 degC per code, as the simulated plant's
    limits: [-45.0, 245.0]
    stuck_after: 250
    status_register: 23
    trip_register: 42
outputs:
  current_a:
    register: 10
    calibration: {gain: 0.0002442002442002442, offset: 0.0}
    raw_range: [0, 4095]
    limits: [0.0, 0.8]
  current_b:
    register: 11
    calibration: {gain: 0.0002442002442002442, offset: 0.0}
    raw_range: [0, 4095]
    limits: [0.0, 0.8]
  enable:
    coil: 16
