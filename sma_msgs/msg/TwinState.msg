# The live twin's answer to one sample (sma_identification/twin, on sma/twin/state):
# the model's free-run prediction beside the measurement, the error and the running
# fit %, so a plot of theta and theta_hat shows where the model leaves the bench.
# Units as sma_msgs/Sample (SI, temperatures in degC); NaN where a channel is not
# measured (torque without a load cell) or a figure is not yet defined.

std_msgs/Header header          # stamp: the sample's stamp (the instant predicted); frame_id "sma_shaft"
uint64 sequence                 # the sample's sequence
string model                    # the model run: "baseline" or the report.json it was read from
uint32 run                      # free run (0, 1, ...): a driver restart or a gap starts a new one
uint32 index                    # the sample's place in its free run: 0 for the sample the run started from

# measured (the sample), predicted (the model on the measured currents), error = measured - predicted
float64 theta                   # rad
float64 theta_hat
float64 theta_error
float64 torque                  # N*m
float64 torque_hat
float64 torque_error
float64 temperature_a           # degC
float64 temperature_a_hat
float64 temperature_a_error
float64 temperature_b           # degC
float64 temperature_b_hat
float64 temperature_b_error
float64 xi_a_hat                # the model's martensite fractions, -
float64 xi_b_hat

# fit % = 100 (1 - ||y - y_hat|| / ||y - mean(y)||) over the last `window` samples of this run
uint32 window
float64 theta_fit_percent
float64 torque_fit_percent
float64 temperature_a_fit_percent
float64 temperature_b_fit_percent

float64 compute_time            # s the prediction of this sample took (the twin's cost)
float64 latency                 # s from the sample's stamp to this prediction's publication
