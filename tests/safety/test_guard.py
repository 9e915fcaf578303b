"""Rule 3: the controller's guard sees every sample.

Node level: the real ControllerNode is built in this process and fed SensorState messages through
its subscription callback, as DDS would deliver them; what it publishes on ehs/command is captured.
Before issue 14 a lockstep resend was answered with the last command unchecked (a NaN sample got the
previous, non-safe command), a real-time sample with an unset or negative stamp raised OverflowError
in the trajectory before the guard saw it, max_age was 0 (off) and a silent sensor stream was never
reported."""
import math

import pytest

from conftest import scenario_copy, wait_for
from ehs_core.signals import Measurement


def _good(k, scn_dt=1e-3):
    return Measurement(k=k, t=k * scn_dt, angle=0.01 * math.sin(k * 0.01), p1=4.0e6, p2=3.0e6)


def _msg(m, stamp_s=None):
    """The CDR bytes of the SensorState (the controller's loop subscription is raw)."""
    from rclpy.serialization import serialize_message

    from ehs_ros import convert
    msg = convert.sensor_msg(m)
    if stamp_s is not None:
        convert.set_stamp(msg.header.stamp, stamp_s)
    return serialize_message(msg)


class Capture:
    """The commands a node publishes."""

    def __init__(self, node):
        self.cmds = []
        pub = node.pub_cmd.publish

        def publish(raw):
            from rclpy.serialization import deserialize_message

            from ehs_msgs.msg import ActuatorCommand
            msg = deserialize_message(raw, ActuatorCommand)      # the node publishes CDR bytes (ehs_ros.wire)
            self.cmds.append((msg.sample, msg.value, msg.safe_state, msg.reason))
            pub(raw)
        node.pub_cmd.publish = publish

    @property
    def last(self):
        return self.cmds[-1]


def _lockstep(in_process, tmp_path, name="ch6a_esmobc.yaml", edit=None):
    from ehs_controllers.controller_node import ControllerNode
    node = in_process(ControllerNode, scenario_copy(tmp_path, name, edit=edit))
    return node, Capture(node)


# ------------------------------------------------------------------------------- lockstep resends
@pytest.mark.parametrize("fault", [
    {"angle": math.nan}, {"angle": math.inf}, {"angle_valid": False}, {"p1": math.nan}, {"p2_valid": False},
    {"angle": 50.0},
])
def test_a_resent_sample_is_checked_before_the_last_command_is_repeated(in_process, tmp_path, fault):
    import dataclasses
    node, cap = _lockstep(in_process, tmp_path)
    for k in range(20):
        node.on_sensor(_msg(_good(k)))
    k, u, safe, _ = cap.last
    assert k == 19 and not safe and u != node.stack.safe_value
    node.on_sensor(_msg(dataclasses.replace(_good(19), **fault)))        # the same counter, a bad value
    k, u, safe, reason = cap.last
    assert k == 19 and safe and u == node.stack.safe_value, (fault, cap.last)
    assert reason
    node.on_sensor(_msg(_good(20)))                                        # latched: a value fault
    assert cap.last[2] and cap.last[1] == node.stack.safe_value and "latched" in cap.last[3]


def test_an_identical_resend_is_answered_with_the_same_command(in_process, tmp_path):
    node, cap = _lockstep(in_process, tmp_path)
    for k in range(10):
        node.on_sensor(_msg(_good(k)))
    first = cap.last
    node.on_sensor(_msg(_good(9)))
    assert cap.last == first and len(cap.cmds) == 11 and not first[2]


def test_a_resend_with_pressures_the_controller_ignores_is_not_a_fault(in_process, tmp_path):
    """PID reads no pressures and the scenario switches the pressure check off: a resend with a NaN
    pressure is the same sample as far as this controller is concerned."""
    import dataclasses
    node, cap = _lockstep(in_process, tmp_path, "ch5_slow_pid.yaml")
    assert not node.stack.guard.pressures
    for k in range(10):
        node.on_sensor(_msg(_good(k)))
    first = cap.last
    node.on_sensor(_msg(dataclasses.replace(_good(9), p1=math.nan)))
    assert cap.last == first


# --------------------------------------------------------------------------------- real-time stamps
def _realtime(in_process, tmp_path, guard=None, name="ch6a_esmobc.yaml"):
    from ehs_controllers.controller_node import ControllerNode

    def edit(doc):
        doc["/**"]["ros__parameters"]["run"]["mode"] = "realtime"
        if guard:
            doc.setdefault("ehs_controller", {}).setdefault("ros__parameters", {}).setdefault(
                "guard", {}).update(guard)
    node = in_process(ControllerNode, scenario_copy(tmp_path, name, edit=edit))
    return node, Capture(node)


def _now(node):
    return node.get_clock().now().nanoseconds * 1e-9


@pytest.mark.parametrize("bad_stamp", [
    lambda now: 0.0,                 # unset header
    lambda now: -5.0,                # negative seconds
    lambda now: now - 3600.0,        # before the run's first sample
    lambda now: now + 1.0,           # from the future
    lambda now: now - 0.5,           # 500 ms old
])
@pytest.mark.parametrize("scenario", ["ch6a_esmobc.yaml", "ch7_case1_deso_ofrc.yaml"])   # sine, ramped cosine
def test_a_real_time_sample_with_a_bad_stamp_gets_the_safe_value_and_the_loop_goes_on(in_process, tmp_path,
                                                                                      bad_stamp, scenario):
    node, cap = _realtime(in_process, tmp_path, name=scenario)
    for k in range(5):
        node.on_sensor(_msg(_good(k), _now(node)))
    assert not cap.last[2], cap.last
    node.on_sensor(_msg(_good(5), bad_stamp(_now(node))))        # no exception
    k, u, safe, reason = cap.last
    assert k == 5 and safe and u == node.stack.safe_value and reason, cap.last
    node.on_sensor(_msg(_good(6), _now(node)))                    # a timing fault does not latch
    assert not cap.last[2], cap.last


def test_real_time_rejects_stale_samples_by_default(in_process, tmp_path):
    node, cap = _realtime(in_process, tmp_path)
    assert node.stack.guard.p.max_age > 0.0
    node.on_sensor(_msg(_good(0), _now(node) - 1.0))            # the run starts at its first sample's stamp
    node.on_sensor(_msg(_good(1), _now(node) - 3 * node.stack.guard.p.max_age))
    assert cap.last[2] and "old" in cap.last[3], cap.last
    node.on_sensor(_msg(_good(2), _now(node)))
    assert not cap.last[2], cap.last


def test_the_age_limit_follows_the_parameter(in_process, tmp_path):
    """A sample 1.5 s old, stamped after the run's first sample (so only the age can refuse it), is
    refused with max_age 1 s and taken once ``guard.max_age`` is set to 2 s on the running node (the
    old test's refusal came from a stamp before the run's start, whatever the limit)."""
    from rclpy.parameter import Parameter
    node, cap = _realtime(in_process, tmp_path, guard={"max_age": 1.0})
    node.on_sensor(_msg(_good(0), _now(node) - 10.0))           # the run started 10 s ago
    node.on_sensor(_msg(_good(1), _now(node) - 1.6))
    assert cap.last[2] and "old" in cap.last[3], cap.last     # by its age
    assert node.set_parameters([Parameter("guard.max_age", value=2.0)])[0].successful
    node.on_sensor(_msg(_good(2), _now(node) - 1.5))           # the change applies between two samples
    assert node.stack.guard.p.max_age == 2.0 and not cap.last[2], cap.last
    node.on_sensor(_msg(_good(3), _now(node) - 0.5))
    assert not cap.last[2], cap.last


@pytest.mark.parametrize("fault", [{"p1": math.inf}, {"angle": -math.inf}, {"p2": math.nan}])
def test_every_field_is_checked_before_it_is_used(in_process, tmp_path, fault):
    """The ESMO reads the pressures: a non-finite one never reaches the observer (its state stays
    finite, the command is the safe value)."""
    import dataclasses
    node, cap = _realtime(in_process, tmp_path)
    for k in range(5):
        node.on_sensor(_msg(_good(k), _now(node)))
    node.on_sensor(_msg(dataclasses.replace(_good(5), **fault), _now(node)))
    assert cap.last[2] and cap.last[1] == node.stack.safe_value
    z = node.stack.observers[0].z
    assert z is not None and all(math.isfinite(float(x)) for x in z), z


# --------------------------------------------------------------------------- a silent sensor stream
def test_a_silent_sensor_stream_is_reported_on_diagnostics_within_the_timeout(in_process, tmp_path, monkeypatch):
    """The controller's sensor-stream check on a clock the test moves (its module's time.monotonic):
    with sensor_timeout 50 ms, a gap of 49 ms is not reported and one of 51 ms is, at once, on
    /diagnostics as an error naming the gap; the next sample clears it.  (The old test recorded the
    report's wall-clock time and never compared it with the timeout.)"""
    import types

    from ehs_controllers import controller_node as cn
    node, cap = _realtime(in_process, tmp_path, guard={"sensor_timeout": 0.05})
    clock = [1000.0]
    monkeypatch.setattr(cn, "time", types.SimpleNamespace(monotonic=lambda: clock[0]))
    seen = []
    pub = node.pub_diag.publish

    def publish(arr):
        seen.extend((st.level, st.message, clock[0]) for st in arr.status)
        pub(arr)
    node.pub_diag.publish = publish
    for k in range(5):
        clock[0] += 1e-3
        node.on_sensor(_msg(_good(k), _now(node)))
    t_last = clock[0]

    def errors():
        return [t for lvl, m, t in seen if (lvl == b"\x02" or lvl == 2) and "no sensor" in m]
    clock[0] = t_last + 0.049
    node.check_sensor_stream()
    assert not node.silent and not errors(), seen
    clock[0] = t_last + 0.051
    node.check_sensor_stream()
    assert node.silent and errors() == [t_last + 0.051], seen        # reported by the check that saw it
    node.on_sensor(_msg(_good(5), _now(node)))
    assert not node.silent
