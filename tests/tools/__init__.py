"""Tests of ehs_tools."""
