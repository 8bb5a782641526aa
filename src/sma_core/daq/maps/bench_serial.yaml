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
    field: ntc_a
    # NTC 100 kOhm B3950 on the low side of a 4.7 kOhm divider, 16-bit ADC: raw -> degC.
    calibration:
      table: [[5757, 230.0], [6650, 220.0], [7708, 210.0], [8963, 200.0], [10451, 190.0], [12212, 180.0], [14287, 170.0], [16719, 160.0], [19541, 150.0], [22773, 140.0], [26412, 130.0], [30417, 120.0], [34707, 110.0], [39153, 100.0], [43590, 90.0], [47836, 80.0], [51722, 70.0], [55116, 60.0], [57945, 50.0], [60198, 40.0], [61914, 30.0], [63167, 20.0], [64043, 10.0], [64631, 0.0], [65010, -10.0], [65244, -20.0], [65382, -30.0], [65458, -40.0]]
    stuck_after: 250
    description: "ADC ch2: NTC glued to wire a"
  temperature_b:
    field: ntc_b
    calibration:
      table: [[5757, 230.0], [6650, 220.0], [7708, 210.0], [8963, 200.0], [10451, 190.0], [12212, 180.0], [14287, 170.0], [16719, 160.0], [19541, 150.0], [22773, 140.0], [26412, 130.0], [30417, 120.0], [34707, 110.0], [39153, 100.0], [43590, 90.0], [47836, 80.0], [51722, 70.0], [55116, 60.0], [57945, 50.0], [60198, 40.0], [61914, 30.0], [63167, 20.0], [64043, 10.0], [64631, 0.0], [65010, -10.0], [65244, -20.0], [65382, -30.0], [65458, -40.0]]
    stuck_after: 250
    description: "ADC ch3: NTC glued to wire b"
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
