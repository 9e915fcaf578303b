"""ehs_ros: the thin ROS 2 layer shared by every ehs node.

ehs_core holds the algorithms and the configuration schema and never imports
rclpy; this package mirrors that schema into declared ROS parameters, converts
messages to and from ehs_core's dataclasses, defines the QoS profiles and topic
names, and runs nodes with signal-safe shutdown.  Nothing here computes control.
"""
