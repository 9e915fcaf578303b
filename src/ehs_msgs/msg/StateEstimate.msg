# What an observer estimates. States are in the thesis coordinates of (2.6)/(2.15):
# x1 [rad], x2 [rad/s], x3 = D P_L / J [rad/s^2], then observer-specific extended states.
std_msgs/Header header
uint64 sample
string observer             # config name of the observer (e.g. desmo, eso4)
string[] state_names
float64[] states
float64 d1                  # lumped mismatched disturbance estimate [rad/s^2] (NaN if not estimated)
float64 d2                  # lumped matched disturbance estimate [rad/s^3] (NaN if not estimated)
