# Channel map of the hardware-in-the-loop bench's serial device (sma-hil-bench):
# the serial.yaml example device, clocked by this host's monotonic clock, on a pty
# whose path the bench prints (it serves at the port below unless told otherwise).
version: 1
device:
  backend: serial
  port: /tmp/sma-hil/ttySMA0   # a symlink to the bench's current pty slave
  baudrate: 921600          # ignored over USB CDC; a UART at 500 Hz needs >= 460800
  timeout: 0.05
  watchdog: 0.1
  clock: host_monotonic     # the bench runs on this host
inputs:
  theta:
    field: pot
    calibration: {gain: 9.587379924285257e-05, offset: -3.141592653589793}
    limits: [-3.14, 3.14]
    stuck_after: 250
    description: "ADC ch0: potentiometer wiper, 2 pi rad over the ADC span"
  torque:
    field: load
    calibration: {gain: 1.52587890625e-06, offset: -0.05}
    limits: [-0.05, 0.05]
    stuck_after: 250
    description: "ADC ch1: load-cell amplifier"
  temperature_a:
    field: tc_a
    # A thermocouple converter reporting 0.1 degC units, as the simulated plant's
    # sensors (sma_core.sensors); serial.yaml shows the NTC-table alternative.
    calibration: {gain: 0.1, offset: -50.0}
    limits: [-45.0, 245.0]
    stuck_after: 250
    description: "thermocouple converter on wire a, 0.1 degC per code"
  temperature_b:
    field: tc_b
    calibration: {gain: 0.1, offset: -50.0}
    limits: [-45.0, 245.0]
    stuck_after: 250
    description: "thermocouple converter on wire b, 0.1 degC per code"
outputs:
  current_a:
    field: dac_a
    calibration: {gain: 0.0002442002442002442, offset: 0.0}
    raw_range: [0, 4095]
    limits: [0.0, 0.8]
  current_b:
    field: dac_b
    calibration: {gain: 0.0002442002442002442, offset: 0.0}
    raw_range: [0, 4095]
    limits: [0.0, 0.8]
  enable:
    field: en
