# The controller's output for one sample.
uint8 MODE_VALVE_VOLTAGE=0  # value is the servo-valve voltage [V]
uint8 MODE_PUMP_SPEED=1     # value is the pump speed [rad/s]
std_msgs/Header header
uint64 sample               # the sensor sample this command answers
uint8 mode
float64 value               # command in SI units, after saturation; never NaN
bool saturated              # the raw command exceeded the output limit
bool safe_state             # the controller outputs its safe value (see reason)
string reason               # why the safe value is output ('' otherwise)
