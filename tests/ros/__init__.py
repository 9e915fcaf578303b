"""Tests of ehs_ros and the nodes of ehs_plant_sim, ehs_controllers, ehs_observers."""
