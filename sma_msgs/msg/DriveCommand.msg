# Differential drive command to the current driver, on /sma/command.
# i_a = i_bias + i_gain*u, i_b = i_bias - i_gain*u (A); the driver clips u to
# [-u_max, u_max] (default 4, so both currents stay in [0, 0.8] A).
# A NaN or inf u is refused by the driver: currents cut, SAFETY_INVALID_COMMAND set.

std_msgs/Header header          # stamp: when the command was computed
float64 u                       # requested differential command, dimensionless
# The sample the command answers: the newest sma/sample the controller used (0: not said,
# e.g. a command profile). The driver reports receipt - sample_stamp as the loop's latency.
uint64 sample_sequence          # its sequence
builtin_interfaces/Time sample_stamp  # its header.stamp
