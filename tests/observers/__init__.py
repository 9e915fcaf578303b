"""Tests of ehs_observers."""
