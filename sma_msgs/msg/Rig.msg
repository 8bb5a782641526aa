# The rig constants of the bench a driver runs (shared/spec/data-format.md, "A rig
# file": the keys r, beam_length, ..., k_load in SI units, temperatures in degC).
# Every driver (sma_plant/plant, daq_driver, replay) publishes it once on sma/rig,
# reliable and transient local, so a controller or a recorder that joins later gets
# it: the controller takes it as its model unless the user names one
# (-p rig:=NAME|PATH). Keys and values are parallel arrays (the rig keys are not all
# valid message field names: E_a, R, T_amb).

std_msgs/Header header          # stamp: when the driver started
string source                   # where the values came from: a rig file, a shipped rig's name, or "defaults"
string[] keys                   # rig keys, in the order of sma_core.rig.RIG_KEYS
float64[] values                # their values, SI units (degC for temperatures)
