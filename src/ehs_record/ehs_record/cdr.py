"""The per-sample messages of a telemetry-ring record, serialized straight to CDR.

The tap turns every record into six messages.  Building them as rclpy objects and serializing them
with ``rclpy.serialization.serialize_message`` costs ~130 us per record here (the Python -> C
conversion of each field, then CDR), which at 1 kHz is most of a core on a 2-core PC: CPU the loop
then misses.  These encoders write the same bytes directly from the record with ``struct`` (plain
CDR, little endian, the encapsulation rosbag2 stores and ``Publisher.publish`` accepts as bytes).
tests/runtime/test_telemetry_ring.py checks them byte for byte against ``serialize_message`` of the
messages ``ehs_ros.convert`` builds, for every topic and several scenarios.

CDR (OMG DDS-XTypes 1.3, XCDR1 as Fast DDS writes it for ROS 2): after the 4-byte encapsulation
header, every primitive is aligned to its own size counted from the end of that header; a string
is a uint32 length including the terminating NUL, then the bytes and the NUL; a sequence is a uint32
count, then its elements.
"""
from __future__ import annotations

import math
import operator
import struct

from ehs_ros.wire import split_ns
from ehs_runtime.telemetry import FIXED, TRUTH_FIXED

_HDR = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")
_ALIGN = tuple(bytes(n) for n in range(8))
_IDX = {name: i for i, name in enumerate(FIXED)}


PADS: list | None = None
"""Set to a list to collect the padding byte ranges of the messages written (the test's mask:
rclpy leaves its padding bytes uninitialised, these encoders write zeros)."""


class _W:
    __slots__ = ("b",)

    def __init__(self):
        self.b = bytearray(_HDR)
        if PADS is not None:
            PADS.clear()

    def pad(self, n: int) -> None:
        r = (len(self.b) - 4) % n
        if r:
            if PADS is not None:
                PADS.append((len(self.b), len(self.b) + n - r))
            self.b += _ALIGN[n - r]

    def u32(self, v: int) -> None:
        self.pad(4)
        self.b += _U32.pack(v)

    def string(self, raw: bytes) -> None:
        """``raw``: the UTF-8 bytes, pre-encoded by the caller."""
        self.pad(4)
        self.b += _U32.pack(len(raw) + 1)
        self.b += raw
        self.b.append(0)

    def stamp(self, t: float) -> None:
        self.pad(4)
        self.b += _I32U32.pack(*split_ns(t))

    def fmt(self, align: int, fmt: str, *values) -> None:
        self.pad(align)
        self.b += struct.pack(fmt, *values)

    def f64seq(self, values) -> None:
        self.u32(len(values))
        if values:
            self.pad(8)
            self.b += struct.pack(f"<{len(values)}d", *values)

    def strseq(self, raws) -> None:
        self.u32(len(raws))
        for r in raws:
            self.string(r)


class RecordEncoder:
    """CDR of the six per-sample messages of a record (ehs_runtime.telemetry layout ``meta``)."""

    def __init__(self, meta: dict, layout, mode_code: int, frame: str = "actuator"):
        self.meta = meta
        self.mode = mode_code
        self.frame = frame.encode()
        self.controller = meta["controller"].encode()
        self.vnames = [n.encode() for n in meta["virtual_names"]]
        self.observer = meta["observer"].encode()
        self.snames = [n.encode() for n in meta["state_names"]]
        self.realtime = meta.get("realtime", True)
        nf = len(FIXED)
        self.nv = len(self.vnames)
        self.ns = len(self.snames)
        self.i_virtual = nf
        self.i_states = nf + layout.n_virtual
        self.i_truth = nf + layout.n_virtual + layout.n_states + layout.n_rates
        truth = meta.get("truth")
        self.model = truth["model"].encode() if truth else b""
        self.tnames = [n.encode() for n in truth["state_names"]] if truth else []
        self._batch_columns(layout)

    def _batch_columns(self, layout) -> None:
        """ehs_msgs/LoopBatch's columns: the record's fixed part (but the reason's string index: the
        reasons go as strings) and the used part of each variable part, in record order."""
        meta = self.meta
        names, idx = [], []
        for i, n in enumerate(FIXED):
            if n != "reason":
                names.append(n)
                idx.append(i)
        i = len(FIXED)
        for prefix, used, room in (("virtual.", meta["virtual_names"], layout.n_virtual),
                                   ("state.", meta["state_names"], layout.n_states),
                                   ("rate.", [f"{j}" for j in range(meta.get("n_rates", 0))], layout.n_rates)):
            names += [prefix + n for n in used]
            idx += range(i, i + len(used))
            i += room
        if meta.get("truth"):
            names += ["truth." + n for n in TRUTH_FIXED]
            idx += range(i, i + len(TRUTH_FIXED))
            tn = meta["truth"]["state_names"]
            names += ["truth_state." + n for n in tn]
            idx += range(i + len(TRUTH_FIXED), i + len(TRUTH_FIXED) + len(tn))
        self.batch_columns = tuple(names)
        self._batch_raw = [n.encode() for n in names]
        self._batch_get = operator.itemgetter(*idx)

    def batch(self, recs, reasons) -> bytes:
        """ehs_msgs/LoopBatch of the records ``recs`` (consecutive samples; ``reasons``: each one's
        reason text as UTF-8 bytes), stamped with the first one's clock."""
        w = _W()
        first = recs[0]
        w.stamp(first[_IDX["stamp"]] if self.realtime else first[_IDX["t"]])
        w.string(b"")
        w.string(self.controller)
        w.string(self.observer)
        w.fmt(8, "<QI", int(first[0]), len(recs))
        w.strseq(self._batch_raw)
        get = self._batch_get
        values = [v for rec in recs for v in get(rec)]
        w.f64seq(values)
        w.strseq(reasons)
        return bytes(w.b)

    def sensor(self, rec) -> bytes:
        w = _W()
        w.stamp(rec[_IDX["stamp"]] if self.realtime else rec[_IDX["t"]])
        w.string(self.frame)
        v = int(rec[_IDX["valid"]])
        w.fmt(8, "<Q3dq3?", int(rec[0]), rec[_IDX["angle"]], rec[_IDX["p1"]], rec[_IDX["p2"]],
              int(rec[_IDX["encoder_counts"]]), bool(v & 1), bool(v & 2), bool(v & 4))
        return bytes(w.b)

    def command(self, rec, reason: bytes) -> bytes:
        w = _W()
        w.stamp(rec[_IDX["t"]])
        w.string(b"")
        w.fmt(8, "<QB", int(rec[0]), self.mode)
        u = rec[_IDX["u"]]
        w.fmt(8, "<d2?", u if math.isfinite(u) else 0.0, bool(rec[_IDX["saturated"]]), bool(rec[_IDX["safe"]]))
        w.string(reason)
        return bytes(w.b)

    def controller_state(self, rec, reason: bytes) -> bytes:
        w = _W()
        w.stamp(rec[_IDX["t"]])
        w.string(b"")
        w.fmt(8, "<Q", int(rec[0]))
        w.string(self.controller)
        w.fmt(8, "<5d", rec[_IDX["r"]], rec[_IDX["r_d"]], rec[_IDX["r_dd"]], rec[_IDX["r_ddd"]], rec[_IDX["e1"]])
        w.strseq(self.vnames)
        w.f64seq(rec[self.i_virtual:self.i_virtual + self.nv])
        w.fmt(8, "<2d2?", rec[_IDX["u_raw"]], rec[_IDX["u"]], bool(rec[_IDX["saturated"]]), bool(rec[_IDX["safe"]]))
        w.string(reason)
        return bytes(w.b)

    def estimate(self, rec) -> bytes:
        w = _W()
        w.stamp(rec[_IDX["t"]])
        w.string(b"")
        w.fmt(8, "<Q", int(rec[0]))
        w.string(self.observer)
        w.strseq(self.snames)
        w.f64seq(rec[self.i_states:self.i_states + self.ns])
        w.fmt(8, "<2d", rec[_IDX["d1"]], rec[_IDX["d2"]])
        return bytes(w.b)

    def truth(self, rec) -> bytes | None:
        if not rec[_IDX["truth"]]:
            return None
        i = self.i_truth
        w = _W()
        w.stamp(rec[_IDX["truth_t"]])
        w.string(b"")
        w.fmt(8, "<Q", int(rec[_IDX["truth_k"]]))
        w.string(self.model)
        w.strseq(self.tnames)
        w.f64seq(rec[i + len(TRUTH_FIXED):i + len(TRUTH_FIXED) + len(self.tnames)])
        w.fmt(8, "<8d", *rec[i:i + len(TRUTH_FIXED)])
        return bytes(w.b)

    def joint_state(self, rec) -> bytes:
        """sensor_msgs/JointState as convert.joint_state_msg(m) builds it (no velocity)."""
        w = _W()
        w.stamp(rec[_IDX["t"]])
        w.string(b"")
        w.strseq([b"actuator"])
        w.f64seq((rec[_IDX["angle"]],))
        w.f64seq(())
        w.f64seq((rec[_IDX["p1"]] - rec[_IDX["p2"]],))
        return bytes(w.b)
