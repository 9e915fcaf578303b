"""ehs_runtime: the ROS-free loop - plant simulator, control stack, offline runners (sampled and
continuous semantics), scenario files, the offline batch and the real-time loop core.  The nodes
and the composed real-time process drive these same objects."""
