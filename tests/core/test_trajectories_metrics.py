"""Trajectories: analytic derivatives; disturbances; metrics (3.41)-(3.43)."""
import math

import pytest

from ehs_core.disturbances import DelayedSine, SineParams
from ehs_core.metrics import WindowError, tracking_metrics
from ehs_core.params import ConfigError
from ehs_core.trajectories import PRESETS, TrajectoryParams, make_trajectory

DEG = math.pi / 180


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_derivatives_match_finite_differences(name):
    f = make_trajectory(TrajectoryParams(type=name))
    h = 1e-5
    for t in (0.05, 0.7, 1.3, 3.9, 7.2):
        r0, rp, rm = f(t), f(t + h), f(t - h)
        assert r0.r_d == pytest.approx((rp.r - rm.r) / (2 * h), rel=1e-6, abs=1e-9)
        assert r0.r_dd == pytest.approx((rp.r_d - rm.r_d) / (2 * h), rel=1e-6, abs=1e-7)
        assert r0.r_ddd == pytest.approx((rp.r_dd - rm.r_dd) / (2 * h), rel=1e-6, abs=1e-5)


def test_preset_values_match_thesis_formulas():
    t = 1.7
    assert make_trajectory(TrajectoryParams(type="ch3"))(t).r == pytest.approx(
        45 * (1 - math.cos(math.pi / 2 * t)) * (1 - math.exp(-t)) * DEG)            # (3.44)
    assert make_trajectory(TrajectoryParams(type="ch5_slow"))(t).r == pytest.approx(
        math.pi / 8 * (1 - math.cos(math.pi / 2 * t)) * (1 - math.exp(-t)))         # (5.53)
    assert make_trajectory(TrajectoryParams(type="ch5_fast"))(t).r == pytest.approx(
        math.pi / 16 * (1 - math.cos(2 * math.pi * t)) * (1 - math.exp(-t)))        # (5.54)
    assert make_trajectory(TrajectoryParams(type="ch6_slow"))(t).r == pytest.approx(
        (30 * math.sin(0.1 * math.pi * t - math.pi / 2) + 35) * DEG)
    assert make_trajectory(TrajectoryParams(type="ch7_case2"))(t).r == pytest.approx(
        (5 + 20 * (1 - math.cos(0.4 * math.pi * t)) * (1 - math.exp(-t))) * DEG)


def test_unknown_trajectory_is_a_clear_error():
    with pytest.raises(ConfigError) as e:
        TrajectoryParams(type="ch5_slowww")
    assert "ch5_slow" in str(e.value) and "valid" in str(e.value)


def test_delayed_sine_3_45():
    d = DelayedSine(SineParams(amplitude=1500.0, omega=math.pi, t_start=20.0))
    assert d(19.999) == 0.0
    assert d(20.5) == pytest.approx(1500 * math.sin(math.pi * 0.5))


def test_phased_sine_4_39():
    d = DelayedSine(SineParams(amplitude=1e6, omega=2 * math.pi, phase=math.pi / 16))
    assert d(0.3) == pytest.approx(1e6 * math.sin(2 * math.pi * 0.3 + math.pi / 16))


def test_metrics_by_hand():
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    e = [9.0, -1.0, 2.0, -3.0, 0.0]
    m = tracking_metrics(t, e, 1.0, 4.0)          # window holds -1, 2, -3, 0
    assert m.n == 4
    assert m.M_e == 3.0                              # (3.41)
    assert m.mu_e == pytest.approx(1.5)              # (3.42)
    assert m.sigma_e == pytest.approx(math.sqrt((0.25 + 0.25 + 2.25 + 2.25) / 4))   # (3.43)
    assert m.rms == pytest.approx(math.sqrt(14 / 4))
    assert m.iae == pytest.approx(1.5 + 2.5 + 1.5)   # trapezoids of |e|


def test_metrics_window_outside_run_is_an_error():
    with pytest.raises(WindowError, match="holds no sample"):
        tracking_metrics([0.0, 1.0], [0.1, 0.2], 5.0, 6.0)
