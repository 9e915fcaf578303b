"""The EHA feasibility check (issue 4: the parameters come first)."""
from dataclasses import replace

import pytest

from ehs_core.files import load_param_set
from ehs_tools.feasibility import EXPERIMENTS, check


def test_table_6_1_cannot_drive_the_experiments():
    p = load_param_set("table_6_1", "eha")
    rows = [check(p, tr, m) for tr, m in EXPERIMENTS]
    assert not any(r.pump_ok for r in rows)
    assert min(r.max_pump_speed for r in rows) > 5 * p.omega_max
    assert all(r.leakage_share > 0.8 for r in rows)          # the pump mostly feeds the leakage


def test_derived_set_can():
    p = load_param_set("eha_bench_derived", "eha")
    rows = [check(p, tr, m) for tr, m in EXPERIMENTS]
    assert all(r.ok for r in rows), rows


def test_check_by_hand_for_a_constant_speed():
    """x1d' = 0.1 rad/s, no load, no friction: dP = B v / D_A, Q = D_A v + C_t dP."""
    from ehs_tools import feasibility
    p = replace(load_param_set("table_6_1", "eha"), A_f=0.0)

    class Ramp:
        def __call__(self, t):
            from ehs_core.signals import Reference
            return Reference(t, 0.1 * t, 0.1, 0.0, 0.0)
    orig = feasibility.make_trajectory
    feasibility.make_trajectory = lambda _p: Ramp()
    try:
        f = check(p, "ch6_slow", 0.0, duration=1.0)
    finally:
        feasibility.make_trajectory = orig
    dp = p.B * 0.1 / p.D_A
    assert f.max_dp == pytest.approx(dp)
    assert f.max_pump_speed == pytest.approx((p.D_A * 0.1 + p.C_t * dp) / p.D_P)
