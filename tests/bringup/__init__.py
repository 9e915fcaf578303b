"""Tests of ehs_bringup (launch files, rt_loop)."""
