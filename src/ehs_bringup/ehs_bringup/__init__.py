"""ehs_bringup: the launch files and the composed real-time process (rt_loop), which wires the
plant or bridge node and the controller node of the separate executables into one loop."""
