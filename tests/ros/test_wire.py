"""The loop's hot-path codecs (ehs_ros.wire) against rclpy's own serialization of the messages
ehs_ros.convert builds: the bytes a process publishes with them must read back as the message
rclpy would have sent, and the decoders must read rclpy's bytes."""
from __future__ import annotations

import dataclasses
import math
import random

import pytest

from ehs_core.signals import Command, Measurement

ser_mod = pytest.importorskip("rclpy.serialization")


def _measurements(n=200, seed=3):
    rnd = random.Random(seed)
    special = [0.0, -0.0, math.inf, -math.inf, 5e-324, 1.7976931348623157e308]
    for i in range(n):
        f = (lambda: rnd.choice(special)) if i % 10 == 9 else (lambda: rnd.uniform(-1e7, 1e7))
        yield Measurement(k=rnd.randrange(0, 2**64), t=0.0, angle=f(), p1=f(), p2=f(),
                          encoder_counts=rnd.randrange(-2**63, 2**63), angle_valid=rnd.random() < 0.5,
                          p1_valid=rnd.random() < 0.5, p2_valid=rnd.random() < 0.5)


def _stamps(rnd):
    return rnd.choice([0.0, 1e-3, 1.8e9 + rnd.random(), rnd.uniform(0, 2e9), 12.000000001])


@pytest.mark.parametrize("frame", ["", "a", "abc", "actuator", "actuator_x", "π-frame", "x" * 13])
def test_sensor_wire_is_rclpys_sensor_state(frame):
    from ehs_msgs.msg import SensorState
    from ehs_ros import convert
    from ehs_ros.wire import SensorWire
    rnd = random.Random(len(frame))
    w = SensorWire(frame)
    for m in _measurements():
        stamp = _stamps(rnd)
        mine = w.encode(m, stamp)
        msg = convert.sensor_msg(dataclasses.replace(m, t=stamp), frame=frame)
        theirs = ser_mod.serialize_message(msg)
        assert len(mine) == len(theirs)
        assert ser_mod.deserialize_message(mine, SensorState) == msg
        # and the decoder reads rclpy's bytes (any frame id) into the same fields
        k, st, angle, p1, p2, enc, av, p1v, p2v = SensorWire.decode(theirs)
        assert (k, angle, p1, p2, enc, av, p1v, p2v) == (m.k, m.angle, m.p1, m.p2, m.encoder_counts,
                                                          m.angle_valid, m.p1_valid, m.p2_valid)
        assert st == convert.stamp_to_s(msg.header.stamp)
        assert SensorWire.measurement(theirs, t=0.25) == convert.measurement(msg, t=0.25)
        assert SensorWire.measurement(mine) == convert.measurement(msg)


def test_sensor_wire_keeps_nan_payloads_bit_exact():
    from ehs_ros.wire import SensorWire
    m = Measurement(k=1, t=0.0, angle=math.nan, p1=1.0, p2=2.0, encoder_counts=0, angle_valid=False,
                    p1_valid=True, p2_valid=True)
    assert math.isnan(SensorWire.decode(SensorWire().encode(m, 0.0))[2])


@pytest.mark.parametrize("reason", ["", "x", "guard: angle 1.9 rad outside [-0.2, 1.6] ü", "r" * 31, "ab"])
def test_command_wire_is_rclpys_actuator_command(reason):
    from ehs_msgs.msg import ActuatorCommand
    from ehs_ros import convert
    from ehs_ros.wire import CommandWire
    rnd = random.Random(len(reason))
    for i in range(200):
        u = rnd.choice([math.nan, math.inf, 0.0, rnd.uniform(-10, 10), -1e300])
        c = Command(u=u, u_raw=u, saturated=rnd.random() < 0.5, e1=0.0, safe=rnd.random() < 0.5, reason=reason)
        k, t = rnd.randrange(0, 2**64), _stamps(rnd)
        mode = rnd.choice(list(convert.MODES))
        mine = CommandWire.command(c, k, t, convert.MODES[mode])
        msg = convert.command_msg(c, k, t, mode)
        theirs = ser_mod.serialize_message(msg)
        assert len(mine) == len(theirs)
        assert ser_mod.deserialize_message(mine, ActuatorCommand) == msg
        assert CommandWire.decode(theirs) == (k, convert.stamp_to_s(msg.header.stamp), msg.mode, msg.value,
                                              msg.saturated, msg.safe_state, reason)


def test_command_wire_reads_any_frame_id():
    """A command from another publisher (a user's controller, `ros2 topic pub`) may carry a frame id."""
    from ehs_msgs.msg import ActuatorCommand
    from ehs_ros.wire import CommandWire
    for frame in ("", "p", "base_link", "abcdefg"):
        msg = ActuatorCommand()
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 5
        msg.sample, msg.mode, msg.value, msg.safe_state, msg.reason = 42, 1, -3.5, True, "stop"
        assert CommandWire.decode(ser_mod.serialize_message(msg)) == (42, 7.000000005, 1, -3.5, False, True, "stop")
