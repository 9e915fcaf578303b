"""ehs_observers: the thesis's state and disturbance observers as ROS-free classes,
plus the observer node.  Algorithm modules import only ehs_core, numpy and the
standard library."""
