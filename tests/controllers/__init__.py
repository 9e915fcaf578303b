"""Tests of ehs_controllers."""
