"""The control stack never lets bad sensor data reach the actuator (ROS-free part)."""
import copy
import math

import pytest

from conftest import load_doc
from ehs_core.schema import controller_config
from ehs_runtime.scenario import node_parameters
from ehs_core.signals import Measurement
from ehs_runtime.stack import ControlStack


@pytest.fixture
def stack():
    doc = copy.deepcopy(load_doc("ch5_slow_pid.yaml"))
    doc["ehs_controller"]["ros__parameters"]["guard"] = {"use_pressures": True, "angle_max": 1.5}
    return ControlStack(controller_config(node_parameters(doc, "ehs_controller")))


def m(k, angle=0.0, p1=5e6, p2=5e6, **kw):
    return Measurement(k=k, t=k * 0.001, angle=angle, p1=p1, p2=p2, **kw)


@pytest.mark.parametrize("bad, why", [
    (dict(angle=math.nan), "angle is nan"),
    (dict(p1=math.inf), "p1 is inf"),
    (dict(angle=3.0), "outside"),
    (dict(p2=9e7), "outside"),
    (dict(p1_valid=False), "p1 flagged invalid"),
])
def test_bad_sample_gives_safe_value_and_reason(stack, bad, why):
    out = stack.step(m(0))
    assert not out.command.safe
    out = stack.step(m(1, **bad))
    c = out.command
    assert c.safe and c.u == 0.0 and why in c.reason
    assert not math.isnan(c.u)


def test_stale_counter_and_stamp(stack):
    stack.step(m(5))
    c = stack.step(m(4)).command
    assert c.safe and "stale" in c.reason


def test_old_sample_in_real_time(stack):
    from dataclasses import replace
    from ehs_core.safety import SensorGuard
    stack.guard = SensorGuard(replace(stack.cfg.guard, max_age=0.01))
    assert not stack.step(m(1), age=0.004).command.safe
    c = stack.step(m(2), age=0.5).command
    assert c.safe and "ms old" in c.reason


def test_fault_latches_until_reset(stack):
    stack.step(m(0))
    stack.step(m(1, angle=math.nan))
    c = stack.step(m(2)).command
    assert c.safe and c.reason.startswith("latched")
    stack.reset()
    assert not stack.step(m(3)).command.safe


def test_nan_from_the_controller_is_caught(stack):
    class Broken:
        def step(self, *a):
            from ehs_core.signals import Command
            return Command(u=math.nan, u_raw=math.nan, saturated=False, e1=0.0)

        def reset(self):
            pass
    stack.controller = Broken()
    c = stack.step(m(0)).command
    assert c.safe and c.u == 0.0 and "not finite" in c.reason


def test_timing_faults_do_not_latch(stack):
    stack.step(m(5))
    assert "stale" in stack.step(m(4)).command.reason
    assert not stack.step(m(6)).command.safe          # the next fresh sample is used again


def test_guard_can_be_unlatched(stack):
    from dataclasses import replace
    from ehs_core.safety import SensorGuard
    stack.guard = SensorGuard(replace(stack.cfg.guard, latch=False))
    stack.step(m(0))
    assert stack.step(m(1, angle=math.nan)).command.safe
    assert not stack.step(m(2)).command.safe
