"""ehs_hw_bridge: the pump bench's hardware, reached over CAN with python-can.

So far: the ROS-free calibrations between SI units and what the MD03 driver and
the 4-20 mA transmitters speak (``calibration``).  The bridge node, the CAN
protocol (DBC), the watchdogs and the bench emulator are issue 5.
"""
