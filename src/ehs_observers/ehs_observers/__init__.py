"""ehs_observers: the thesis's state and disturbance observers as plug-ins (ROS-free classes on
the kernel's Observer interface, registered as ``ehs.observers`` entry points in setup.py), plus
the shadow observer node.  Algorithm modules import only ehs_core, numpy and the standard library."""
