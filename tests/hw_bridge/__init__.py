"""Tests of ehs_hw_bridge."""
