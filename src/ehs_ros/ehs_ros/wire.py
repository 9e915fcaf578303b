"""The loop's two hot-path messages (SensorState, ActuatorCommand) as CDR bytes, without rclpy
message objects.

A sample crosses two processes per tick (sensor -> controller -> command).  With rclpy message
objects each side pays the Python <-> C conversion of every field on top of the serialization:
measured on plant_node + controller_node in real time at 1 kHz (this 2-core VM, p50 / p99 of
5,000 ticks), the controller's take + conversion of a SensorState was 82 / 309 us and each
publish 71-74 / 191-258 us, against a step of 28 us.  rclpy publishes ``bytes`` as an already
serialized message and takes one raw (``take_message(type, raw=True)``), so these codecs write
and read the same bytes with one precompiled ``struct`` each (docs/realtime.md, "The
separate-process real-time graph").

CDR (OMG DDS-XTypes 1.3, XCDR1, little endian as Fast DDS writes for ROS 2): a 4-byte
encapsulation header, then every primitive aligned to its own size counted from the end of that
header; a string is a uint32 length including the terminating NUL, then its bytes and the NUL.
tests/ros/test_wire.py checks both codecs byte for byte against ``serialize_message`` of the
messages :mod:`ehs_ros.convert` builds, and the decoders against ``deserialize_message``.
"""
from __future__ import annotations

import math
import struct

from ehs_core.signals import Measurement

_HDR = b"\x00\x01\x00\x00"
_HEAD = struct.Struct("<4xiII")            # stamp, then the frame id's length
_SENSOR_BODY = struct.Struct("<Q3dq3?")


def _pad(n: int, align: int) -> int:
    """Bytes of padding after ``n`` bytes of payload before an ``align``-aligned field."""
    return (-n) % align


def split_ns(t: float) -> tuple:
    """``t`` [s] as builtin_interfaces/Time's (sec, nanosec), whole nanoseconds (as convert.set_stamp)."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def _head(b: bytes) -> tuple:
    """(stamp [s], offset of the 8-aligned field after the header's frame id) of a message with a Header."""
    sec, nsec, n = _HEAD.unpack_from(b, 0)
    at = 4 + 12 + n                                 # payload offset 12 + n, plus the 4-byte encapsulation
    return sec + nsec * 1e-9, at + _pad(at - 4, 8)


_SAMPLE = struct.Struct("<Q")


def stamp_of(b: bytes) -> float:
    """The header stamp [s] of a message that starts with a std_msgs/Header, from its CDR bytes."""
    return _head(b)[0]


def sample_of(b: bytes) -> int:
    """The ``sample`` field of a message whose first field after its Header is ``uint64 sample``
    (SensorState, ActuatorCommand, ControllerState, PlantTruth, StateEstimate), from its CDR bytes."""
    return _SAMPLE.unpack_from(b, _head(b)[1])[0]


class SensorWire:
    """ehs_msgs/SensorState <-> :class:`ehs_core.signals.Measurement` (+ the header's stamp).

    The frame id is fixed per codec (the loop's publishers use one), so the encoder is one
    ``struct`` of the header, stamp, frame and fields; the decoder accepts any frame id."""

    def __init__(self, frame: str = "actuator"):
        raw = frame.encode()
        self.frame = frame
        head = 8 + 4 + len(raw) + 1                   # stamp, string length, bytes + NUL
        pad = _pad(head, 8)
        # stamp | frame_id | pad | sample Q, angle p1 p2 d, encoder q, three bools
        self._enc = struct.Struct(f"<4siII{len(raw) + 1}s{pad}xQ3dq3?")
        self._frame_raw = raw + b"\x00"

    def encode(self, m: Measurement, stamp: float) -> bytes:
        """CDR bytes of the SensorState ``convert.sensor_msg`` builds, with header stamp ``stamp`` [s]."""
        sec, nsec = split_ns(stamp)
        return self._enc.pack(_HDR, sec, nsec, len(self._frame_raw), self._frame_raw, m.k, m.angle, m.p1, m.p2,
                              m.encoder_counts, m.angle_valid, m.p1_valid, m.p2_valid)

    @staticmethod
    def decode(b: bytes) -> tuple:
        """``(sample, stamp [s], angle, p1, p2, encoder_counts, angle_valid, p1_valid, p2_valid)``."""
        stamp, at = _head(b)
        k, angle, p1, p2, enc, av, p1v, p2v = _SENSOR_BODY.unpack_from(b, at)
        return k, stamp, angle, p1, p2, enc, av, p1v, p2v

    @staticmethod
    def to_measurement(fields: tuple, t: float) -> Measurement:
        """:meth:`decode`'s fields as a Measurement at sample time ``t``."""
        k, _stamp, angle, p1, p2, enc, av, p1v, p2v = fields
        return Measurement(k=k, t=t, angle=angle, p1=p1, p2=p2, encoder_counts=enc, angle_valid=av,
                           p1_valid=p1v, p2_valid=p2v)

    @classmethod
    def measurement(cls, b: bytes, t: float | None = None) -> Measurement:
        """The Measurement of ``convert.measurement`` (``t`` overrides the stamp)."""
        fields = cls.decode(b)
        return cls.to_measurement(fields, fields[1] if t is None else t)


class CommandWire:
    """ehs_msgs/ActuatorCommand <-> a tuple.  The encoder leaves the header's frame id empty, as
    ``convert.command_msg`` does; the decoder accepts any frame id."""

    # stamp | frame '' (len 1, NUL) | pad 3 | sample Q | mode B | pad 7 | value d | saturated, safe ?? |
    # pad 2 | reason length I, then the reason's bytes + NUL
    _ENC = struct.Struct("<4siII1s3xQB7xd2?2xI")
    _BODY = struct.Struct("<QB7xd2?2xI")            # from the 8-aligned sample on

    @classmethod
    def encode(cls, k: int, t: float, mode: int, value: float, saturated: bool, safe: bool,
               reason: str = "") -> bytes:
        """CDR bytes of the ActuatorCommand ``convert.command_msg`` builds (NaN goes out as 0)."""
        sec, nsec = split_ns(t)
        raw = reason.encode() if reason else b""
        return cls._ENC.pack(_HDR, sec, nsec, 1, b"\x00", k, mode, value if math.isfinite(value) else 0.0,
                             saturated, safe, len(raw) + 1) + raw + b"\x00"

    @classmethod
    def command(cls, c, k: int, t: float, mode: int) -> bytes:
        """From an :class:`ehs_core.signals.Command`."""
        return cls.encode(k, t, mode, c.u, c.saturated, c.safe, c.reason)

    @classmethod
    def decode(cls, b: bytes) -> tuple:
        """``(sample, stamp [s], mode, value, saturated, safe_state, reason)``."""
        stamp, at = _head(b)
        k, mode, value, sat, safe, n = cls._BODY.unpack_from(b, at)
        at += cls._BODY.size
        reason = b[at:at + n - 1].decode() if n > 1 else ""
        return k, stamp, mode, value, sat, safe, reason
