# Channel map: Advantech ADAM-6024 (6 AI, 2 AO, 2 DI, 2 DO) on Modbus TCP.
# 0-based protocol addresses: holding register N is the manual's 4(N+1) (40001 = 0),
# coil N is the manual's 0(N+1) (00017 = 16). Set each AI's input range to +-10 V and
# each AO's to 0-10 V in the module's utility; the calibrations below assume so.
# The ADAM-6024 converts about 10 AI samples per second in total: run the driver at
# rate:=10.0 (or less) with it; for 500 Hz use a faster Modbus device or the serial DAQ.
version: 1
device:
  backend: modbus
  host: 10.0.0.1            # the module's factory address; change to yours
  port: 502
  unit_id: 1
  timeout: 0.2
  table: holding
  identity: {register: 210, expect: 0x6024}   # 40211, module name
inputs:
  theta:
    register: 0             # AI0 (40001): precision potentiometer, 2 pi rad over +-10 V
    type: uint16
    calibration: {gain: 9.587379924285257e-05, offset: -3.141592653589793}
    limits: [-3.14, 3.14]
    stuck_after: 0          # an ADAM at 10 Hz with a quiet pot may repeat codes: off
    status_register: 20     # 40021, AI0 status
    description: "AI0 +-10 V: potentiometer wiper; ends at +-10 V reference"
  torque:
    register: 1             # AI1: load-cell bridge amplifier, +-0.05 N*m over +-10 V
    type: uint16
    calibration: {gain: 1.52587890625e-06, offset: -0.05}
    limits: [-0.05, 0.05]
    status_register: 21
    description: "AI1 +-10 V: flexure load cell through its bridge amplifier"
  temperature_a:
    register: 2             # AI2: thermocouple transmitter, -50..250 degC over +-10 V
    type: uint16
    calibration: {gain: 0.00457763671875, offset: -50.0}
    limits: [-45.0, 245.0]  # outside: open or shorted thermocouple
    status_register: 22
    description: "AI2 +-10 V: type-K transmitter on wire a"
  temperature_b:
    register: 3
    type: uint16
    calibration: {gain: 0.00457763671875, offset: -50.0}
    limits: [-45.0, 245.0]
    status_register: 23
    description: "AI3 +-10 V: type-K transmitter on wire b"
outputs:
  current_a:
    register: 10            # AO0 (40011): 0-10 V, 12-bit, into the wire-a current source (0.1 A/V)
    type: uint16
    calibration: {gain: 0.0002442002442002442, offset: 0.0}
    raw_range: [0, 4095]
    limits: [0.0, 0.8]
    description: "AO0 0-10 V -> current source a, 1 A at 10 V"
  current_b:
    register: 11            # AO1 (40012)
    type: uint16
    calibration: {gain: 0.0002442002442002442, offset: 0.0}
    raw_range: [0, 4095]
    limits: [0.0, 0.8]
    description: "AO1 0-10 V -> current source b, 1 A at 10 V"
  enable:
    coil: 16                # DO0 (00017): current-driver enable relay
    description: "DO0: enable input of both current sources (off = 0 A)"
