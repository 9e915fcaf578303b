"""ehs_core: the ROS-free kernel of ehs_adrc.

Models, parameter sets, integrators, trajectories, disturbance profiles, metrics,
registries and the sampled closed loop.  Nothing here imports rclpy or reads a
clock; everything is plain Python floats (numpy where arrays help).
"""
__version__ = "0.1.0"
