"""ehs_controllers: the thesis's controllers as plug-ins (ROS-free classes on the kernel's
Controller interface, registered as ``ehs.controllers`` entry points in setup.py), plus the
controller node.  Algorithm modules import only ehs_core, numpy and the standard library; the
node converts messages, calls the control stack and publishes.
"""
