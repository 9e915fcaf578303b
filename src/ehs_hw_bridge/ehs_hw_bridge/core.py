"""The bridge's logic, ROS-free and clock-free (every call gets the time ``t`` [s]).

Frames in -> :class:`~ehs_core.signals.Measurement`; pump-speed commands -> MotorCommand
frames; and the safety layer the MD03 lacks (it has no communication watchdog).  Whatever the
controller does, the bridge alone stops the pump (stop frame, latched fault) on:

* command watchdog: once commands flow, none for ``command_timeout``;
* sensor timeouts: once frames flow, no EncoderCounts for ``sensor_timeout``, or samples whose
  Pressures frame never came for ``sensor_timeout`` (their pressures are flagged invalid at once);
* an invalid transmitter reading: a current outside the NAMUR NE 43 band (3.6-21 mA: a broken
  wire reads 0 mA, a short > 21 mA);
* the board's own faults: HeartbeatBoard state 3 (the board latched a fault: BoardStatus.Fault says
  which), the hardwired e-stop chain open, a board heartbeat that stops for ``board_timeout``, and
  a board that does not hear the PC (state 0) for ``board_timeout`` after activation; the MD03's
  limiter flags (current limit, over-temperature) are reported, and judged by the board, which
  latches when they hold (a normal start raises them for a moment);
* a board reboot (HeartbeatBoard.BootId changes): the board's encoder counter restarted at 0, so
  the angle is unknown; latched, and the output stays disabled until the homing move (``homing.*``)
  has found the encoder's index again;
* software angle limits and a pressure limit;
* a command in another mode than the pump's (a valve voltage is never sent as rad/s);
* e-stop.

A fault latches (output stays stopped) until :meth:`reset`, which says what it cleared and what
is still present; while a fault condition is present the output is not enabled again.  After
(re)activation the output limit ramps from 0 to full over ``rearm_ramp`` from the first command
that follows, so a reset never steps the pump to full speed (not even when the controller starts
late).  The state machine follows ros2_control's lifecycle: ``inactive``
(configured: bus open, output disabled, every command sent as stop), ``active`` (commands go
out), ``homing`` (the bridge's own slow move to the encoder's index; the controller's commands are
sent as stop), ``fault``.  Bad frames are counted by kind and ignored.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ehs_core.params import ConfigError, ParamSet, pfield
from ehs_core.sensors import EncoderParams
from ehs_core.signals import Measurement

from .calibration import MD03Params, TransmitterParams, md03_command, pressure_from_current
from .protocol import Codec, FrameError

INACTIVE, ACTIVE, HOMING, FAULT = "inactive", "active", "homing", "fault"
HB_STATE = {INACTIVE: 1, ACTIVE: 2, HOMING: 2, FAULT: 3}
BOARD_INIT, BOARD_OK = 0, 1
# BoardStatus.Fault and HeartbeatBoard.ResetCause (firmware/ehs_fw/protocol.py, config/can/ehs_bench.dbc)
BOARD_FAULTS = {0: "none", 1: "no PC heartbeat", 2: "no MotorCommand", 3: "I2C error with the MD03",
                4: "MD03 current limit held", 5: "MD03 over-temperature held", 6: "hardwired e-stop open",
                7: "firmware error"}
RESET_CAUSES = {0: "soft reset", 1: "power on", 2: "hard reset (the reset button)", 3: "watchdog", 4: "deep sleep"}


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
class HomingParams(ParamSet):
    """Finding the encoder's zero: the board's counter restarts at 0 at every boot, so the calibration's
    ``encoder.zero_offset`` holds only until the board resets.  The homing move turns the pump slowly
    until the board reports an index (Z) edge, whose count it latched in hardware, and puts that count
    at ``index_angle`` (commissioning's homing step measures it).  Read-only while running."""
    enabled: bool = pfield(False, doc="the encoder's index is wired and index_angle commissioned: homing can find "
                           "the zero (false: after a board reboot the bridge refuses to drive until it is "
                           "restarted with a new calibration)", runtime=False)
    index_angle: float = pfield(0.0, doc="the actuator angle at the encoder's index edge (commissioning stores it)",
                                unit="rad", lo=-100.0, hi=100.0, runtime=False)
    required_at_start: bool = pfield(False, doc="home after every start of the bridge too, not only after a board "
                                     "reboot it saw (the board may have been power-cycled while no bridge ran)",
                                     runtime=False)
    boot_id: int = pfield(-1, doc="HeartbeatBoard.BootId of the board's boot in which encoder.zero_offset was "
                          "measured (commissioning writes it): a bridge that starts on another boot of the board "
                          "(it was power-cycled while no bridge ran) refuses to drive until homed; -1: not known",
                          lo=-1, hi=0xFFFF, runtime=False)
    speed: float = pfield(3.0, doc="pump speed of the homing move (slow: the stop after the index edge takes a "
                          "sample)", unit="rad/s", lo=-50.0, hi=50.0, runtime=False)
    window: float = pfield(0.6, doc="the homing move stops with a fault once it has travelled this far from its "
                           "start without an index edge", unit="rad", lo=0.0, lo_open=True, hi=7.0, runtime=False)
    timeout: float = pfield(30.0, doc="... or after this long", unit="s", lo=0.1, hi=600.0, runtime=False)

    def validate(self):
        if self.speed == 0.0:
            raise ConfigError("homing.speed", "must not be 0 (its sign is the direction of the homing move)")


@dataclass(frozen=True)
class BridgeParams:
    md03: MD03Params = field(default_factory=MD03Params)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    transmitter: TransmitterParams = field(default_factory=TransmitterParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    homing: HomingParams = field(default_factory=HomingParams)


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
        self.k_board = None      # ... and the sample it came after (sample_clock)
        self.t_armed = None      # the first command after the output was (re)enabled: the re-arm ramp
                                 # starts there (None while active: at the next command)
        self.t_active = None     # when the output was last enabled
        self.t_first = None      # the first EncoderCounts since then
        self.k_first = None
        self.board_state = None  # HeartbeatBoard.State (None: none seen); drive commands only at 1 (ok)
        self.boot_id = None      # HeartbeatBoard.BootId of the board's boot the bridge knows
        self.reset_cause = None
        self.reboots = 0
        self.rebooted = ""       # what the last reboot was (for the reply and the diagnostics)
        self.zero = p.encoder.zero_offset   # the angle at count 0: the calibration's, then the homing's
        self.homed = not p.homing.required_at_start
        self.homing = None       # (t0, counts0, edges0) while the homing move runs
        self.homing_result = ""  # what the last homing move found
        self.index = (0, 0)      # EncoderIndex: (edges since the board's boot, the count latched at the last)
        self.last_counts = None
        self.heartbeat_state = None   # HeartbeatPC.State to send instead of the lifecycle's (commissioning)
        self.heartbeat_enabled = True # false: no HeartbeatPC at all (commissioning's trial of the board's watchdog)
        # lockstep (a board process that runs on the run's clock): every HeartbeatPC goes with the answer to a
        # sample (sample_heartbeat), none on the wall clock, so that each run's board hears the same frames
        # at the same samples; a state change is said with the next answer
        self.lockstep = False
        # lockstep, with any emulated board (a process of its own or the bridge's thread): the board's frames
        # come at the run's pace (its heartbeat every 100 samples), so the watchdogs that judge the board -
        # heartbeat, "not ready" - count the run's samples (k dt), not wall time.  On the wall clock a lockstep
        # run slowed by the machine (a ros2 CLI call, issue 36) tripped "board heartbeat: none for 373-433 ms"
        # while the board was well; a board that stops sampling is still caught by the sensor timeout
        self.sample_clock = False
        self._hb_state_sent = None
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
        # each condition judged on what the last frames say (not on a validity flag that a lost frame also
        # clears: a reset after a silence named an in-band 8 mA transmitter as the fault)
        for name, mA in (("P1", self.currents[0]), ("P2", self.currents[1])):
            if self.t_press is not None and math.isfinite(mA) and not tx.fault_low <= mA <= tx.fault_high:
                out.append(f"pressure transmitter {name}: {mA:.2f} mA outside [{tx.fault_low:g}, {tx.fault_high:g}] mA")
        if self.t_press is not None and max(self.p1, self.p2) > s.pressure_max:
            out.append(f"pressure limit: P1 {self.p1:.3g} Pa, P2 {self.p2:.3g} Pa > {s.pressure_max:.3g} Pa")
        if self.last_counts is not None and self.homed:
            angle = self.p.encoder.direction * self.last_counts / self.cpr + self.zero
            if not s.angle_min <= angle <= s.angle_max:
                out.append(f"angle limit: {angle:.4f} rad outside [{s.angle_min}, {s.angle_max}] (move it back by "
                           "hand, or widen safety.angle_min/max)")
        if self.status.get("EstopOpen"):
            out.append("board: the hardwired e-stop chain is open")
        code = int(self.status.get("Fault", 0))
        if self.board_state == 3 or code:
            what = BOARD_FAULTS.get(code, f"code {code}") if code else "its BoardStatus names the cause"
            out.append(f"board: fault latched on the board ({what}; it re-arms when the cause is gone and the "
                       "bridge goes inactive)")
        silent = self._since(t, self.t_board, self.k_board) if self.t_board is not None else 0.0
        if silent > s.board_timeout:
            out.append(f"board heartbeat: none for {1e3 * silent:.0f} ms"
                       + (" of the run's samples" if self.sample_clock else ""))
        if self.t_enc is not None and t - self.t_enc > s.sensor_timeout:
            out.append(f"sensor timeout: no EncoderCounts frame for {1e3 * (t - self.t_enc):.0f} ms")
        # a lost Pressures frame shows when the next sample's EncoderCounts comes first; frames queued
        # behind a stall of this process are not lost (the sample completes when they are read)
        if self.press_missing_since is not None and t - self.press_missing_since > s.sensor_timeout:
            out.append(f"sensor timeout: no Pressures frame for {1e3 * (t - self.t_press):.0f} ms "
                       "while EncoderCounts go on")
        if not self.homed:
            since = self.rebooted or "the bridge started (homing.required_at_start)"
            how = "run the homing move (~/home)" if self.p.homing.enabled else \
                "homing is not commissioned (homing.enabled false): restart the bridge with a calibration made " \
                "since the board's last boot"
            out.append(f"encoder not homed since {since}: {how}")
        return out

    def _since(self, t: float, t0: float, k0: int | None) -> float:
        """Seconds since (t0, sample k0): on the run's sample clock with ``sample_clock``, else the wall's."""
        if self.sample_clock and k0 is not None and self.dt is not None:
            return (self.k - k0) * self.dt
        return t - t0

    def limiters(self) -> list[str]:
        """The MD03's limiter flags of the last BoardStatus (reported; the board judges how long they hold)."""
        return [what for bit, what in (("CurrentLimit", "MD03 current limit active"),
                                       ("OverTemperature", "MD03 thermal limit active")) if self.status.get(bit)]

    def activate(self, t: float) -> None:
        if self.state == FAULT:
            raise RuntimeError(f"cannot activate with a latched fault: {self.fault} (reset first)")
        present = self.problems(t)
        if present:
            raise RuntimeError(f"cannot activate: {'; '.join(present)}")
        if self.state != ACTIVE:
            self.t_armed = None                           # the ramp starts at the next command
        self.state = ACTIVE
        self.t_active = t
        self.t_first = self.k_first = None
        self.t_cmd = None

    def deactivate(self) -> tuple[int, bytes]:
        if self.state in (ACTIVE, HOMING):
            self.state = INACTIVE
            self.homing = None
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
            self.homing = None
        return self.stop_frame()

    # --- homing -------------------------------------------------------------------------------------
    def start_homing(self, t: float) -> None:
        """Start the homing move (from inactive, with no fault latched and nothing else present)."""
        h = self.p.homing
        if not h.enabled:
            raise RuntimeError("homing is not commissioned (homing.enabled false, no index_angle)")
        if self.state != INACTIVE:
            raise RuntimeError(f"homing starts from inactive (the output disabled, no latched fault); "
                               f"the bridge is {self.state}{': ' + self.fault if self.fault else ''}")
        present = [x for x in self.problems(t) if not x.startswith(("encoder not homed", "angle limit"))]
        if present:                              # (the angle is not known before the index is found)
            raise RuntimeError(f"cannot home: {'; '.join(present)}")
        if self.last_counts is None:
            raise RuntimeError("cannot home: no EncoderCounts from the board yet")
        self.state = HOMING
        self.t_active = t
        self.t_first = self.k_first = None
        self.t_armed = None
        self.homing = (t, self.last_counts, self.index[0])
        self.homing_result = ""

    def homing_step(self, t: float):
        """Called with each complete sample while homing: the frame to send (the homing command, or the
        stop once the index is found or the move failed)."""
        if self.state != HOMING or self.homing is None:
            return None
        h, e = self.p.homing, self.p.encoder
        t0, c0, edges0 = self.homing
        if self.index[0] != edges0:                        # an index edge: its count was latched in hardware
            counts = self.index[1]
            old = self.zero
            self.zero = h.index_angle - e.direction * counts / self.cpr
            self.homed = True
            self.homing = None
            self.state = INACTIVE
            travel = abs(self.last_counts - c0) / self.cpr
            self.homing_result = (f"index found at count {counts} after {travel:.4f} rad in {t - t0:.2f} s: the zero "
                                  f"offset is {self.zero:.6f} rad (was {old:.6f})")
            return self.stop_frame()
        travel = abs(self.last_counts - c0) / self.cpr
        if travel > h.window:
            self.homing_result = f"homing failed: no index edge within {h.window:g} rad of the start"
            return self.trip(self.homing_result, t)
        if t - t0 > h.timeout:
            self.homing_result = f"homing failed: no index edge within {h.timeout:g} s"
            return self.trip(self.homing_result, t)
        d, byte, _sat = md03_command(h.speed, self.p.md03)
        self.seq = (self.seq + 1) & 0xFF
        return self.codec.encode("MotorCommand", {"Direction": d, "Speed": byte,
                                                  "Acceleration": self.p.md03.acceleration, "Sequence": self.seq})

    # --- PC -> board -----------------------------------------------------------------------------
    def stop_frame(self, sample: int | None = None) -> tuple[int, bytes]:
        """A stop; ``sample`` (lockstep): the sample it answers, as MotorCommand.Sequence, so that a lockstep
        board goes on stepping while the output is stopped (a latched run runs to its end, stopped)."""
        self.seq = (sample & 0xFF) if sample is not None else (self.seq + 1) & 0xFF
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
            return self.stop_frame(sample), False
        if self.state != ACTIVE or self.board_state != BOARD_OK:
            return self.stop_frame(sample), False          # (a board that has not said 'ok' is not driven)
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
        samples in every run.  With ``lockstep`` set (the bridge of such a board) these are the only
        heartbeats, and a state change goes with the next answer; else :meth:`tick`'s wall-clock
        heartbeats go on beside them."""
        if self.dt is None:
            return None
        changed = self.lockstep and self._hb_state_sent != self._hb_state()
        if not changed and k % max(1, round(self.p.safety.heartbeat_period / self.dt)):
            return None
        return self.heartbeat_frame(t, sample=True)

    def _hb_state(self) -> int:
        return HB_STATE[self.state] if self.heartbeat_state is None else self.heartbeat_state

    def heartbeat_frame(self, t: float, sample: bool = False) -> tuple[int, bytes] | None:
        """HeartbeatPC with the bridge's state, now (also sent at once when the state changes); None while
        ``heartbeat_enabled`` is false, and in lockstep unless ``sample`` (it goes with a sample's answer)."""
        if not self.heartbeat_enabled or (self.lockstep and not sample):
            return None
        return self._heartbeat_pc(t, self._hb_state())

    def _heartbeat_pc(self, t: float, st: int) -> tuple[int, bytes]:
        """One HeartbeatPC with State ``st``, counted and noted as sent at ``t``."""
        self.t_hb = t
        self.hb = (self.hb + 1) & 0xFF
        self._hb_state_sent = st
        return self.codec.encode("HeartbeatPC", {"Counter": self.hb, "State": st})

    def boot_ack(self, t: float) -> list:
        """The answer to a board that says it has not heard the PC since its boot (HeartbeatBoard State 0),
        once its boot id has been judged (a new one latched "board rebooted" before this is reached): the
        board takes a boot up only through the PC's idle (firmware/ehs_fw/logic.py), so HeartbeatPC State 1
        goes first, then the bridge's own state when that is another.  Sent at once, also in lockstep: the
        board's frame, not a clock, calls for it, so a run stays deterministic."""
        if not self.heartbeat_enabled:
            return []
        own = self._hb_state()
        return [self._heartbeat_pc(t, st) for st in ((1,) if own == 1 else (1, own))]

    def tick(self, t: float) -> list:
        """Watchdogs and heartbeat; the frames to send now."""
        out = []
        s = self.p.safety
        # samples flow while the output is enabled, but the board does not say it hears the PC: its drive
        # commands are refused by the board; judged from the first sample after the activation (a board
        # that sends nothing yet is no fault: the sensor watchdog arms with the first frame too)
        unready = self._since(t, self.t_first, self.k_first) if self.t_first is not None else 0.0
        if self.state in (ACTIVE, HOMING) and self.board_state != BOARD_OK and unready > s.board_timeout:
            what = "none" if self.board_state is None else f"State {self.board_state}"
            out.append(self.trip(f"board: not ready {1e3 * unready:.0f} ms after its first sample with the "
                                 f"output enabled (HeartbeatBoard {what}: it does not hear the PC's heartbeat)", t))
        if self.state == HOMING:
            for problem in self.problems(t):
                if problem.startswith(("sensor timeout", "board heartbeat")):
                    out.append(self.trip(problem, t))
                    break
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
        if self.heartbeat_due(t):
            out.append(self.heartbeat_frame(t))
        return out

    def heartbeat_due(self, t: float) -> bool:
        return self.heartbeat_enabled and not self.lockstep and t - self.t_hb >= self.p.safety.heartbeat_period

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
        if name == "EncoderIndex":
            self.index = (int(v["Edges"]), int(v["Counts"]))
            return None, []
        if name in ("BoardStatus", "HeartbeatBoard"):
            if name == "BoardStatus":
                self.status = v
            else:
                self.t_board, self.k_board = t, self.k
                self.board_state = int(v["State"])
                boot, cause = int(v["BootId"]), int(v["ResetCause"])
                if self.boot_id is None:
                    self.boot_id, self.reset_cause = boot, cause
                    h = self.p.homing
                    if h.boot_id >= 0 and boot != h.boot_id and self.homed:
                        # the calibration's zero belongs to another boot of the board: its counter restarted
                        self.homed = False
                        self.rebooted = (f"the board booted since the calibration (boot id {boot:#06x}, the "
                                         f"calibration's homing.boot_id {h.boot_id:#06x})")
                elif boot != self.boot_id:
                    return None, [self._rebooted(boot, cause, t)]
            problems = [p for p in self.problems(t) if p.startswith("board:")]
            if self.state in (ACTIVE, HOMING) and problems:
                return None, [self.trip(problems[0], t)]
            if name == "HeartbeatBoard" and self.board_state == BOARD_INIT and self.state != FAULT:
                return None, self.boot_ack(t)
            return None, []
        if name != "EncoderCounts":
            return None, []
        stale = None
        self.last_counts = int(v["Counts"])
        if self.t_first is None and self.state in (ACTIVE, HOMING):
            self.t_first, self.k_first = t, self.k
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
        angle = e.direction * counts / self.cpr + self.zero       # as ehs_core.sensors
        self.pending = (self.k, t, angle, counts)
        s = self.p.safety
        if self.state == ACTIVE and not (s.angle_min <= angle <= s.angle_max):
            return stale, [self.trip(f"angle limit: {angle:.4f} rad outside [{s.angle_min}, {s.angle_max}]", t)]
        if self.state in (ACTIVE, HOMING) and self.press_missing_since is not None \
                and t - self.press_missing_since > s.sensor_timeout:
            # judged on the samples too, not only by tick() on an empty queue: a caller that always
            # finds its next sample queued never sees one (both times are arrival times: no stall trips it)
            lost = [x for x in self.problems(t) if x.startswith("sensor timeout: no Pressures")]
            if lost:
                return stale, [self.trip(lost[0], t)]
        return stale, []

    def _rebooted(self, boot: int, cause: int, t: float):
        """The board booted again: its counter restarted at 0 (the angle is unknown until homed), its
        sample counter too.  Latched in any state; the stop frame to send."""
        old = self.boot_id
        self.boot_id, self.reset_cause = boot, cause
        self.reboots += 1
        self.homed = False
        self.rebooted = (f"board rebooted (boot id {old:#06x} -> {boot:#06x}, reset cause: "
                         f"{RESET_CAUSES.get(cause, cause)}; its encoder counter restarted at 0)")
        if self.state == FAULT and not self.fault.startswith("board rebooted"):
            self.fault = f"{self.rebooted}, after: {self.fault}"
        return self.trip(self.rebooted, t)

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
        if self.state in (ACTIVE, HOMING):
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
