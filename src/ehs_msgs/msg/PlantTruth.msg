# Ground truth from the simulator (absent on the bench).
std_msgs/Header header
uint64 sample
string model                # valve | eha
string[] state_names        # the physical integration state
float64[] states
float64 x1                  # thesis coordinates, w.r.t. the nominal model
float64 x2
float64 x3
float64 d1                  # true lumped mismatched disturbance of (2.6)/(2.15) [rad/s^2]
float64 d2                  # true lumped matched disturbance [rad/s^3]
float64 u                   # input applied over the last interval (after actuator saturation)
float64 p1                  # true chamber pressures [Pa]
float64 p2
