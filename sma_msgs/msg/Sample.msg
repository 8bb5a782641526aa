# One DAQ sample: every channel of one instant, so recording and fitting need
# no time alignment. Published by the driver (sma_plant/plant, sma_plant/daq_driver,
# sma_plant/replay) on /sma/sample at the DAQ rate (500 Hz default).
# Units are SI except temperatures (degrees Celsius). A channel the bench does
# not have is NaN (e.g. torque with no load cell).

std_msgs/Header header          # stamp: instant the channels were sampled; frame_id: "sma_shaft"
uint64 sequence                 # driver's sample counter, +1 per sample; a gap means a lost sample

float64 theta                   # shaft angle, rad (potentiometer)
float64 torque                  # load-cell torque T_l, N*m (NaN: no load cell)
float64 temperature_a           # wire a temperature, degC
float64 temperature_b           # wire b temperature, degC
float64 current_a               # wire a current actually applied, A
float64 current_b               # wire b current actually applied, A
float64 u                       # drive command actually applied (after clipping and safety), [-u_max, u_max]
float64 u_requested             # last command received, before clipping (NaN: none received)

uint8 SAFETY_OK = 0
uint8 SAFETY_STALE_COMMAND = 1  # bit: no command within command_timeout: both currents cut
uint8 SAFETY_OVER_TEMPERATURE = 2  # bit: a wire over temperature_limit: both currents cut
uint8 SAFETY_INVALID_COMMAND = 4   # bit: last command was NaN/inf: ignored, currents cut
uint8 SAFETY_DEVICE_FAULT = 8      # bit: DAQ device error: outputs driven safe
uint8 safety                    # OR of the bits above; 0 = drive enabled
