"""The bridge's logic, ROS-free and clock-free (every call gets the time ``t`` [s]).

Frames in -> :class:`~ehs_core.signals.Measurement`; pump-speed commands -> MotorCommand
frames; and the safety layer the MD03 lacks (it has no communication watchdog):

* command watchdog: once commands flow, none for ``command_timeout`` -> stop, fault;
* sensor timeout: once encoder frames flow, none for ``sensor_timeout`` -> stop, sensors
  invalid, fault;
* software angle limits and a pressure limit -> stop, fault;
* e-stop -> stop, fault.

A fault latches (output stays stopped) until :meth:`reset`.  The state machine follows
ros2_control's lifecycle: ``inactive`` (configured: bus open, output disabled, every
command sent as stop), ``active`` (commands go out), ``fault``.  Bad frames are counted
by kind and ignored.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ehs_core.params import ConfigError, ParamSet, pfield
from ehs_core.sensors import EncoderParams
from ehs_core.signals import Measurement

from .calibration import MD03Params, TransmitterParams, md03_command, pressure_from_current
from .protocol import Codec, FrameError

INACTIVE, ACTIVE, FAULT = "inactive", "active", "fault"
HB_STATE = {INACTIVE: 1, ACTIVE: 2, FAULT: 3}


@dataclass(frozen=True)
class SafetyParams(ParamSet):
    command_timeout: float = pfield(0.02, doc="stop when no command for this long (once commands flow)", unit="s",
                                    lo=0.0, lo_open=True)
    sensor_timeout: float = pfield(0.02, doc="stop when no encoder frame for this long (once frames flow)",
                                   unit="s", lo=0.0, lo_open=True)
    angle_min: float = pfield(-0.2, doc="software angle limit, low", unit="rad")
    angle_max: float = pfield(1.6, doc="software angle limit, high", unit="rad")
    pressure_max: float = pfield(1.2e7, doc="stop when P1 or P2 exceeds this", unit="Pa", lo=0.0, lo_open=True)
    heartbeat_period: float = pfield(0.1, doc="HeartbeatPC period", unit="s", lo=0.0, lo_open=True)

    def validate(self):
        if self.angle_max <= self.angle_min:
            raise ConfigError("safety.angle_max", f"must exceed angle_min ({self.angle_min})")


@dataclass(frozen=True)
class BridgeParams:
    md03: MD03Params = field(default_factory=MD03Params)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    transmitter: TransmitterParams = field(default_factory=TransmitterParams)
    safety: SafetyParams = field(default_factory=SafetyParams)


class BridgeCore:
    def __init__(self, p: BridgeParams, codec: Codec):
        self.p = p
        self.codec = codec
        self.cpr = p.encoder.counts_per_rad
        self.state = INACTIVE
        self.fault = ""
        self.bad = {"unknown_id": 0, "wrong_dlc": 0, "undecodable": 0, "counter_jump": 0}
        self.frames_in = 0
        self.seq = 0
        self.hb = 0
        self.t_hb = -math.inf
        self.t_cmd = None        # last command time (watchdog armed once set)
        self.t_enc = None        # last encoder frame time
        self.k = -1              # unwrapped sample counter
        self.raw_sample = None
        self.p1 = math.nan
        self.p2 = math.nan
        self.p_valid = (False, False)
        self.status = {}
        self.pending = None      # (k, t, angle, counts) of an encoder frame awaiting its Pressures

    # --- lifecycle ------------------------------------------------------------------------------
    def activate(self, t: float) -> None:
        if self.state == FAULT:
            raise RuntimeError(f"cannot activate with a latched fault: {self.fault} (reset first)")
        self.state = ACTIVE
        self.t_cmd = None

    def deactivate(self) -> tuple[int, bytes]:
        if self.state == ACTIVE:
            self.state = INACTIVE
        return self.stop_frame()

    def reset(self) -> str:
        was = self.fault
        self.fault = ""
        self.state = INACTIVE
        self.t_cmd = None
        return was

    def trip(self, reason: str, t: float) -> tuple[int, bytes] | None:
        """Enter the fault state (first cause kept); return the stop frame to send now."""
        if self.state != FAULT:
            self.state = FAULT
            self.fault = reason
        return self.stop_frame()

    # --- PC -> board -----------------------------------------------------------------------------
    def stop_frame(self) -> tuple[int, bytes]:
        self.seq = (self.seq + 1) & 0xFF
        return self.codec.encode("MotorCommand", {"Direction": 0, "Speed": 0, "Acceleration": self.p.md03.acceleration,
                                                  "Sequence": self.seq})

    def is_stop(self, frame) -> bool:
        """A MotorCommand frame with direction stop and speed 0 (the dead band included)."""
        arb_id, data = frame
        return arb_id == self.codec.id_of["MotorCommand"] and data[1] == 0 and (data[0] & 0x3) == 0

    def command(self, omega: float, t: float, sample: int | None = None) -> tuple[tuple[int, bytes], bool]:
        """Pump speed [rad/s] -> (MotorCommand frame, saturated).  Stop unless active."""
        self.t_cmd = t
        if self.state != ACTIVE:
            return self.stop_frame(), False
        d, byte, sat = md03_command(omega, self.p.md03)
        self.seq = (sample & 0xFF) if sample is not None else (self.seq + 1) & 0xFF
        frame = self.codec.encode("MotorCommand", {"Direction": d, "Speed": byte,
                                                   "Acceleration": self.p.md03.acceleration, "Sequence": self.seq})
        return frame, sat

    def tick(self, t: float) -> list:
        """Watchdogs and heartbeat; the frames to send now."""
        out = []
        s = self.p.safety
        if self.state == ACTIVE:
            if self.t_cmd is not None and t - self.t_cmd > s.command_timeout:
                out.append(self.trip(f"command watchdog: no command for {1e3 * (t - self.t_cmd):.0f} ms", t))
            elif self.t_enc is not None and t - self.t_enc > s.sensor_timeout:
                self.p_valid = (False, False)
                out.append(self.trip(f"sensor timeout: no encoder frame for {1e3 * (t - self.t_enc):.0f} ms", t))
        if t - self.t_hb >= s.heartbeat_period:
            self.t_hb = t
            self.hb = (self.hb + 1) & 0xFF
            out.append(self.codec.encode("HeartbeatPC", {"Counter": self.hb, "State": HB_STATE[self.state]}))
        return out

    # --- board -> PC -----------------------------------------------------------------------------
    def on_frame(self, arb_id: int, data: bytes, t: float):
        """Returns (measurement or None, frames to send now).  Bad frames are counted, never raised."""
        try:
            name, v = self.codec.decode(arb_id, data)
        except FrameError as e:
            self.bad[e.kind] += 1
            return None, []
        self.frames_in += 1
        if name == "Pressures":
            p = self.p.transmitter
            self.p1, ok1 = pressure_from_current(v["P1Current"], p)
            self.p2, ok2 = pressure_from_current(v["P2Current"], p)
            self.p_valid = (ok1, ok2)
            frames = []
            if self.state == ACTIVE and max(self.p1 if ok1 else 0.0, self.p2 if ok2 else 0.0) > self.p.safety.pressure_max:
                frames = [self.trip(f"pressure limit: P1 {self.p1:.3g} Pa, P2 {self.p2:.3g} Pa "
                                    f"> {self.p.safety.pressure_max:.3g} Pa", t)]
            # the sample is complete: the board sends Pressures right after EncoderCounts of a sample
            return self._complete(), frames
        if name == "BoardStatus":
            self.status = v
            return None, []
        if name != "EncoderCounts":
            return None, []
        stale = self._complete() if self.pending is not None else None   # Pressures lost: last ones kept
        raw = int(v["Sample"])
        if self.raw_sample is None:
            self.k = 0
        else:
            step = (raw - self.raw_sample) & 0xFFFF
            if step not in (0, 1):
                self.bad["counter_jump"] += 1     # frames lost (or a garbled counter): k follows the board
            self.k += step                        # 0: the board resent the same sample
        self.raw_sample = raw
        self.t_enc = t
        e = self.p.encoder
        counts = int(v["Counts"])
        angle = e.direction * counts / self.cpr + e.zero_offset   # as ehs_core.sensors
        self.pending = (self.k, t, angle, counts)
        s = self.p.safety
        if self.state == ACTIVE and not (s.angle_min <= angle <= s.angle_max):
            return stale, [self.trip(f"angle limit: {angle:.4f} rad outside [{s.angle_min}, {s.angle_max}]", t)]
        return stale, []

    def _complete(self):
        """The pending encoder sample with the latest pressures, as a Measurement (None if none pending)."""
        if self.pending is None:
            return None
        k, t, angle, counts = self.pending
        self.pending = None
        return Measurement(k=k, t=t, angle=angle, p1=self.p1, p2=self.p2, encoder_counts=counts,
                           angle_valid=True, p1_valid=self.p_valid[0], p2_valid=self.p_valid[1])
