"""ehs_core: the ROS-free kernel of ehs_adrc, the ground floor every other package stands on.

Plug-in interfaces and their entry-point registries, plant models, signals, parameter sets,
integrators, trajectories, disturbances, sensor models, metrics and the configuration schema.
Nothing here imports rclpy, names another package of the project or reads a clock;
everything is plain Python floats (numpy where arrays help).
"""
__version__ = "0.1.0"
