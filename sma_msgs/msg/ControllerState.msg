# The controller's own signals, one per control period, on /sma/controller/state,
# so a person can plot why it did what it did.

std_msgs/Header header
uint64 sample_sequence          # sequence of the newest sample this period used (0: none yet)
string law                      # "fl" or "smc"
string mode                     # "position" or "torque"
float64 reference               # theta_d (rad) or T_ld (N*m)
float64 reference_rate          # first derivative of the reference
float64 measured                # theta (rad) or T_l (N*m) used by the law
float64 error                   # measured - reference
float64 xi_a                    # martensite fraction estimate, wire a (-)
float64 xi_b                    # martensite fraction estimate, wire b (-)
float64 sliding_variable        # s of the SMC law (NaN for FL)
float64 virtual_input           # U of eqs. 22/34 (rad/s^3 or N*m/s)
float64 u                       # command sent, after clipping to [-4, 4]
bool saturated                  # true when u was clipped or the discriminant was negative
bool safe_state                 # true when the output is held safe (stale or invalid measurement)
string reason                   # why safe_state is set ("" when not)
