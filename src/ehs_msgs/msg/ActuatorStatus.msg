# The actuator side's state: the CAN bridge, or the simulated plant in real time.  Published
# latched on every change (and at 1 Hz).  While it is not ACTIVE the controller outputs its safe
# value and freezes its integrators and observers, so nothing winds up during a stop.
uint8 INACTIVE=1            # configured, output disabled: every command goes out as stop
uint8 ACTIVE=2              # commands go out
uint8 FAULT=3               # a latched fault stopped the actuator; ~/reset of its node clears it
std_msgs/Header header
uint8 state
string source               # "bridge" or "sim"
string fault                # the latched fault ('' unless FAULT)
uint64 sample               # the last sample when the state changed
