"""Tests of ehs_core, the kernel."""
