# Internals of the controller for one sample.
std_msgs/Header header
uint64 sample
string controller           # config name (e.g. pid, desmo_bc)
float64 reference           # x1d [rad]
float64 reference_d1        # x1d' [rad/s]
float64 reference_d2        # x1d'' [rad/s^2]
float64 reference_d3        # x1d''' [rad/s^3]
float64 tracking_error      # e1 = x1 - x1d [rad] (measured x1)
string[] virtual_names      # e.g. alpha1, alpha2, or P, I, D, FF
float64[] virtual_controls
float64 command_raw         # before saturation
float64 command             # after saturation (what ActuatorCommand.value carries)
bool saturated
bool safe_state
string reason
