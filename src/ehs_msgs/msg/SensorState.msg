# One sample of the actuator's sensors, in SI units.
# Published by the simulated plant (ehs_plant_sim) or the hardware bridge (ehs_hw_bridge).
std_msgs/Header header      # stamp = sample time (sim time in lockstep)
uint64 sample               # sample counter k, +1 per sample
float64 angle               # actuator angle [rad]
float64 p1                  # forward chamber pressure [Pa]
float64 p2                  # reverse chamber pressure [Pa]
int64 encoder_counts        # raw incremental encoder count (x4 quadrature)
bool angle_valid
bool p1_valid
bool p2_valid
