"""The bridge's logic, ROS-free and clock-free (every call gets the time ``t`` [s]).

Frames in -> :class:`~ehs_core.signals.Measurement`; pump-speed commands -> MotorCommand
frames; and the safety layer the MD03 lacks (it has no communication watchdog).  Whatever the
controller does, the bridge alone stops the pump (stop frame, latched fault) on:

* command watchdog: once commands flow, none for ``command_timeout``;
* sensor timeouts: once frames flow, no EncoderCounts for ``sensor_timeout``, or samples whose
  Pressures frame never came for ``sensor_timeout`` (their pressures are flagged invalid at once);
* an invalid transmitter reading: a current outside the NAMUR NE 43 band (3.6-21 mA: a broken
  wire reads 0 mA, a short > 21 mA);
* the board's own faults: BoardStatus over-temperature or current limit, HeartbeatBoard state 3
  (fault), and a board heartbeat that stops for ``board_timeout``;
* software angle limits and a pressure limit;
* a command in another mode than the pump's (a valve voltage is never sent as rad/s);
* e-stop.

A fault latches (output stays stopped) until :meth:`reset`, which says what it cleared and what
is still present; while a fault condition is present the output is not enabled again.  After
(re)activation the output limit ramps from 0 to full over ``rearm_ramp`` from the first command
that follows, so a reset never steps the pump to full speed (not even when the controller starts
late).  The state machine follows ros2_control's lifecycle: ``inactive``
(configured: bus open, output disabled, every command sent as stop), ``active`` (commands go
out), ``fault``.  Bad frames are counted by kind and ignored.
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
    """The bridge's own safety layer (live: a change applies from the next frame on)."""
    command_timeout: float = pfield(0.02, doc="stop when no command for this long (once commands flow)", unit="s",
                                    lo=0.0, lo_open=True, hi=5.0)
    sensor_timeout: float = pfield(0.02, doc="stop when no EncoderCounts, or no Pressures, frame for this long "
                                   "(once frames flow)", unit="s", lo=0.0, lo_open=True, hi=5.0)
    board_timeout: float = pfield(0.35, doc="stop when no HeartbeatBoard for this long (the board sends one every "
                                  "100 ms)", unit="s", lo=0.0, lo_open=True, hi=5.0)
    angle_min: float = pfield(-0.2, doc="software angle limit, low (inside the encoder's range and the stroke)",
                              unit="rad", lo=-100.0, hi=100.0)
    angle_max: float = pfield(1.6, doc="software angle limit, high (inside the encoder's range and the stroke)",
                              unit="rad", lo=-100.0, hi=100.0)
    pressure_max: float = pfield(1.2e7, doc="stop when P1 or P2 exceeds this (inside the transmitters' range)",
                                 unit="Pa", lo=0.0, lo_open=True, hi=1.0e9)
    heartbeat_period: float = pfield(0.1, doc="HeartbeatPC period (the board stops the motor after 200 ms without)",
                                     unit="s", lo=0.01, hi=0.15)
    rearm_ramp: float = pfield(0.5, doc="after (re)activation the output limit ramps from 0 to full over this "
                               "long, so a reset never steps the pump (0 = no ramp)", unit="s", lo=0.0, hi=10.0)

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
    def __init__(self, p: BridgeParams, codec: Codec, dt: float | None = None):
        """``dt``: samples are stamped t = k dt (the board's sample clock); None: with their arrival."""
        self.p = p
        self.codec = codec
        self.dt = dt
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
        self.t_press = None      # last Pressures frame time
        self.t_board = None      # last HeartbeatBoard time (the board watchdog is armed by the first)
        self.t_armed = None      # the first command after the output was (re)enabled: the re-arm ramp
                                 # starts there (None while active: at the next command)
        self.board_state = 1
        self.k = -1              # unwrapped sample counter
        self.raw_sample = None
        self.p1 = math.nan
        self.p2 = math.nan
        self.currents = (math.nan, math.nan)
        self.p_valid = (False, False)
        self.status = {}
        self.pending = None      # (k, t, angle, counts) of an encoder frame awaiting its Pressures
        self.stale_pressures = 0
        self.press_missing_since = None   # the first encoder frame whose Pressures never came (cleared by one)

    def apply(self, p: BridgeParams) -> None:
        """New (validated) parameters from the next frame on (the live ones are the safety limits)."""
        self.p = p

    # --- lifecycle ------------------------------------------------------------------------------
    def problems(self, t: float) -> list[str]:
        """The fault conditions present now (what would trip again at once)."""
        out = []
        s, tx = self.p.safety, self.p.transmitter
        for name, ok, mA in (("P1", self.p_valid[0], self.currents[0]), ("P2", self.p_valid[1], self.currents[1])):
            if self.t_press is not None and not ok and math.isfinite(mA):
                out.append(f"pressure transmitter {name}: {mA:.2f} mA outside [{tx.fault_low:g}, {tx.fault_high:g}] mA")
        for bit, what in (("OverTemperature", "MD03 over-temperature"), ("CurrentLimit", "MD03 current limit")):
            if self.status.get(bit):
                out.append(f"board: {what}")
        if self.board_state == 3:
            out.append("board: HeartbeatBoard reports its fault state (3)")
        if self.t_board is not None and t - self.t_board > s.board_timeout:
            out.append(f"board heartbeat: none for {1e3 * (t - self.t_board):.0f} ms")
        if self.t_enc is not None and t - self.t_enc > s.sensor_timeout:
            out.append(f"sensor timeout: no EncoderCounts frame for {1e3 * (t - self.t_enc):.0f} ms")
        # a lost Pressures frame shows when the next sample's EncoderCounts comes first; frames queued
        # behind a stall of this process are not lost (the sample completes when they are read)
        if self.press_missing_since is not None and t - self.press_missing_since > s.sensor_timeout:
            out.append(f"sensor timeout: no Pressures frame for {1e3 * (t - self.t_press):.0f} ms "
                       "while EncoderCounts go on")
        return out

    def activate(self, t: float) -> None:
        if self.state == FAULT:
            raise RuntimeError(f"cannot activate with a latched fault: {self.fault} (reset first)")
        present = self.problems(t)
        if present:
            raise RuntimeError(f"cannot activate: {'; '.join(present)}")
        if self.state != ACTIVE:
            self.t_armed = None                           # the ramp starts at the next command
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

    def full_speed(self) -> float:
        """The pump speed [rad/s] of the MD03's largest speed register value."""
        m = self.p.md03
        return (m.speed_max_byte - m.offset) / m.gain

    def command(self, omega: float, t: float, sample: int | None = None,
                pump_speed: bool = True, t_run: float | None = None) -> tuple[tuple[int, bytes], bool]:
        """Pump speed [rad/s] -> (MotorCommand frame, saturated).  Stop unless active; a command
        of another mode (``pump_speed`` false) trips.  ``t`` is the watchdogs' clock; ``t_run`` the
        re-arm ramp's (the run's sample clock in lockstep, so that the ramp covers the same samples
        however fast the run goes; default ``t``)."""
        self.t_cmd = t
        if not pump_speed:
            if self.state == ACTIVE:
                return self.trip("a command in another mode than pump speed (a valve voltage?) reached the "
                                 "pump bridge", t), False
            return self.stop_frame(), False
        if self.state != ACTIVE:
            return self.stop_frame(), False
        ramp = self.p.safety.rearm_ramp
        tr = t if t_run is None else t_run
        if self.t_armed is None:
            self.t_armed = tr
        if ramp > 0.0 and tr - self.t_armed < ramp and math.isfinite(omega):
            cap = self.full_speed() * max(tr - self.t_armed, 0.0) / ramp
            omega = min(max(omega, -cap), cap)            # no step to full speed after a reset
        d, byte, sat = md03_command(omega, self.p.md03)
        self.seq = (sample & 0xFF) if sample is not None else (self.seq + 1) & 0xFF
        frame = self.codec.encode("MotorCommand", {"Direction": d, "Speed": byte,
                                                   "Acceleration": self.p.md03.acceleration, "Sequence": self.seq})
        return frame, sat

    def sample_heartbeat(self, k: int, t: float):
        """Lockstep: the HeartbeatPC frame due with the answer to sample ``k`` (one every
        heartbeat_period of the run's clock, k dt), or None.  A board that judges the PC by the
        run's pace (firmware/sim_board.py in lockstep) then sees the same heartbeats at the same
        samples in every run; :meth:`tick`'s wall-clock heartbeats go on beside them."""
        if self.dt is None or k % max(1, round(self.p.safety.heartbeat_period / self.dt)):
            return None
        self.t_hb = t
        self.hb = (self.hb + 1) & 0xFF
        return self.codec.encode("HeartbeatPC", {"Counter": self.hb, "State": HB_STATE[self.state]})

    def tick(self, t: float) -> list:
        """Watchdogs and heartbeat; the frames to send now."""
        out = []
        s = self.p.safety
        if self.state == ACTIVE:
            if self.t_cmd is not None and t - self.t_cmd > s.command_timeout:
                out.append(self.trip(f"command watchdog: no command for {1e3 * (t - self.t_cmd):.0f} ms", t))
            else:
                for problem in self.problems(t):          # sensor timeouts, the board's heartbeat
                    if problem.startswith("sensor timeout"):
                        self.p_valid = (False, False)
                    if problem.startswith(("sensor timeout", "board heartbeat")):
                        out.append(self.trip(problem, t))
                        break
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
            return self._on_pressures(v, t)
        if name in ("BoardStatus", "HeartbeatBoard"):
            if name == "BoardStatus":
                self.status = v
            else:
                self.t_board = t
                self.board_state = int(v["State"])
            problems = [p for p in self.problems(t) if p.startswith("board:")]
            if self.state == ACTIVE and problems:
                return None, [self.trip(problems[0], t)]
            return None, []
        if name != "EncoderCounts":
            return None, []
        stale = None
        if self.pending is not None:                       # its Pressures frame was lost
            self.p_valid = (False, False)                  # the last pressures are not this sample's
            self.stale_pressures += 1
            if self.press_missing_since is None:
                self.press_missing_since = self.pending[1]
            stale = self._complete()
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

    def _on_pressures(self, v: dict, t: float):
        p = self.p.transmitter
        self.t_press = t
        self.press_missing_since = None
        self.currents = (float(v["P1Current"]), float(v["P2Current"]))
        self.p1, ok1 = pressure_from_current(v["P1Current"], p)
        self.p2, ok2 = pressure_from_current(v["P2Current"], p)
        self.p1 -= p.p1_offset                   # the transmitters' zero offsets (commissioning)
        self.p2 -= p.p2_offset
        self.p_valid = (ok1, ok2)
        frames = []
        if self.state == ACTIVE:
            bad = [x for x in self.problems(t) if x.startswith("pressure transmitter")]
            if bad:                          # an invalid reading is a fault, never a pressure of 0 Pa
                frames = [self.trip(bad[0], t)]
            elif max(self.p1, self.p2) > self.p.safety.pressure_max:
                frames = [self.trip(f"pressure limit: P1 {self.p1:.3g} Pa, P2 {self.p2:.3g} Pa "
                                    f"> {self.p.safety.pressure_max:.3g} Pa", t)]
        # the sample is complete: the board sends Pressures right after EncoderCounts of a sample
        return self._complete(), frames

    def _complete(self):
        """The pending encoder sample with the latest pressures, as a Measurement (None if none pending)."""
        if self.pending is None:
            return None
        k, t, angle, counts = self.pending
        self.pending = None
        return Measurement(k=k, t=t if self.dt is None else k * self.dt, angle=angle, p1=self.p1, p2=self.p2,
                           encoder_counts=counts, angle_valid=True, p1_valid=self.p_valid[0], p2_valid=self.p_valid[1])
