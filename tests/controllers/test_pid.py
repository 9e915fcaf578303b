"""PID / PIDVFF: the (7.47) law, filtered derivative, anti-windup, output limits."""
import math

import pytest

from ehs_controllers.pid import PID, PIDVFF, PIDParams, PIDVFFParams
from ehs_core.params import ConfigError
from ehs_core.signals import NO_ESTIMATE, Limits, Measurement, Reference

LIM = Limits(-10.0, 10.0)


def step(c, r, y, k, dt=0.001, rd=0.0):
    return c.step(Reference(k * dt, r, rd), Measurement(k=k, t=k * dt, angle=y), NO_ESTIMATE, dt)


def test_proportional_and_integral():
    c = PID(PIDParams(kp=2.0, ki=10.0), None, LIM)
    out = step(c, 1.0, 0.0, 0)           # e = 1
    assert out.u == pytest.approx(2.0 + 10.0 * 1.0 * 0.001)
    out = step(c, 1.0, 0.0, 1)
    assert out.u == pytest.approx(2.0 + 10.0 * 2 * 0.001)
    assert out.e1 == -1.0                 # e1 = x1 - x1d


def test_unfiltered_derivative_is_backward_difference():
    c = PID(PIDParams(kp=0.0, kd=0.5), None, LIM)
    assert step(c, 0.0, 0.0, 0).u == 0.0                  # no derivative on the first sample
    assert step(c, 0.0, -0.001, 1).u == pytest.approx(0.5 * 0.001 / 0.001)


def test_filtered_derivative_is_first_order_lag_of_the_derivative():
    tf, dt = 0.01, 0.001
    c = PID(PIDParams(kp=0.0, kd=1.0, derivative_tc=tf), None, Limits(-1e9, 1e9))
    step(c, 0.0, 0.0, 0)
    # error ramps at 1/s: the raw derivative is 1; the filtered one approaches 1 with time constant tf
    outs = [step(c, 0.0, -(k * dt), k).u for k in range(1, 200)]
    assert outs[0] == pytest.approx(dt / (tf + dt))
    assert outs[-1] == pytest.approx(1.0, rel=1e-6)
    k63 = next(i for i, v in enumerate(outs) if v >= 1 - math.exp(-1))
    assert 8 <= k63 <= 12                 # ~ tf / dt samples


def test_output_limits_and_clamp_antiwindup():
    c = PID(PIDParams(kp=100.0, ki=1000.0), None, LIM)
    for k in range(500):
        out = step(c, 1.0, 0.0, k)
    assert out.u == 10.0 and out.saturated and out.u_raw > 10.0
    assert c.integral == 0.0      # saturated from the first sample on: conditional integration never starts
    # error reverses: the output leaves saturation at once (no wound-up integral to unwind)
    out = step(c, -0.05, 0.0, 501)
    assert not out.saturated


def test_without_antiwindup_the_integral_winds_up():
    c = PID(PIDParams(kp=100.0, ki=1000.0, antiwindup="none"), None, LIM)
    for k in range(500):
        step(c, 1.0, 0.0, k)
    assert c.integral == pytest.approx(1000.0 * 1.0 * 0.001 * 500)


def test_back_calculation_bounds_the_integral():
    c = PID(PIDParams(kp=100.0, ki=1000.0, antiwindup="back_calculation", kt=200.0), None, LIM)
    for k in range(5000):
        out = step(c, 1.0, 0.0, k)
    # equilibrium: ki e = kt (u_raw - u) -> u_raw - 10 = 1000/200 = 5
    assert out.u_raw == pytest.approx(15.0, rel=1e-3)
    assert out.u == 10.0


def test_pidvff_adds_kv_times_reference_velocity():
    c = PIDVFF(PIDVFFParams(kp=0.0, kv=115.0), None, Limits(-1e3, 1e3))
    assert step(c, 0.0, 0.0, 0, rd=0.2).u == pytest.approx(23.0)


def test_invalid_gains():
    with pytest.raises(ConfigError, match="kp"):
        PIDParams(kp=-1.0)
    with pytest.raises(ConfigError, match="antiwindup"):
        PIDParams(kp=1.0, antiwindup="sometimes")
