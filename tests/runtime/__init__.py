"""Tests of ehs_runtime (offline runners, batch, the real-time loop core)."""
