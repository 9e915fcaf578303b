"""Commissioning: bring a new pump bench up, step by step, and write its calibration file.

    ./ehs commission BENCH.yaml [--out calibration.yaml] [--report report.json] [--yes]
    ros2 run ehs_hw_bridge commission BENCH.yaml ...

ROS-free: it talks to the I/O board over CAN as the bridge does (its own
:class:`~ehs_hw_bridge.core.BridgeCore` decodes the frames, :class:`~ehs_hw_bridge.bridge_io.BridgeIO`
with the calibration found drives the safety steps), in real time, answering every sample.  With the
bench file's ``emulator.enabled`` (``can.interface: virtual``) it runs the bench emulator in this
process, with the rig's truth from ``emulator.rig_*``: a try-out without hardware, and the test
(tests/hw_bridge/test_commission.py) that it finds what was injected.

The steps, each with its limits and a pass/fail (docs/commissioning.md has the procedure and the
reasons for each limit):

1. **link** - HeartbeatBoard seen and not in its fault state; the sample rate measured from the
   EncoderCounts frames; frames lost (sample-counter jumps, samples without their Pressures).
2. **transmitters** - the operator vents the circuit (both chambers at the tank pressure); each
   loop current inside the NAMUR NE 43 band; each transmitter's zero offset = its mean reading
   minus the tank pressure.
3. **md03** - a staircase of the MD03 speed register in each direction while the actuator stands
   still (below its breakaway pressure): the pump's flow at each step is the pressurised chamber's
   continuity equation, thesis (2.10)/(2.11) with the actuator at rest,
   ``D_P w = V_i/beta_e dP_i/dt (+/-) C_t (P1 - P2)``, from the nominal model; a line through
   |w| against the register value gives the dead band (where it crosses 0) and the gain (its
   slope); the sign of the flow under 'forward' gives the motor's direction.  The forward
   staircase goes on until the actuator moves (the small commanded move of the next step).
4. **encoder** - direction: the sign of the count change when positive pump flow moves the
   actuator (positive flow into chamber 1 raises the angle, the model's convention); zero: the
   count at rest, where the load stands at ``reference_angle``.
5. **safety** - with the calibration found: e-stop, command timeout and the angle limit, each
   triggered while the pump runs and seen to stop (the pump's flow estimate drops to nothing,
   the stop frame went out within the limit).

The calibration file holds only what commissioning found (md03 offset, gain, direction; encoder
direction and zero; the transmitters' offsets) as an ``ehs_bridge`` section: give it after the
bench file (``--params-file BENCH.yaml --params-file calibration.yaml``) and the bridge uses it.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ehs_core.deadzone import delivered_pump_speed
from ehs_core.params import ConfigError, ParamSet, from_mapping, pfield

from .calibration import FORWARD, REVERSE, STOP
from .core import BridgeCore, BridgeParams

COMMISSION_NODE = "ehs_commission"


@dataclass(frozen=True)
class CommissionParams(ParamSet):
    """The procedure's settings and limits (the ``ehs_commission`` section of the bench file)."""
    reference_angle: float = pfield(0.0, doc="the angle at which the load stands when commissioning starts (an "
                                    "inclinometer reading, or the end stop's angle): the encoder's zero", unit="rad",
                                    lo=-10.0, hi=10.0)
    tank_pressure: float = pfield(0.0, doc="the pressure in both chambers with the circuit vented (gauge)", unit="Pa",
                                  lo=-1.0e5, hi=1.0e6)
    link_seconds: float = pfield(2.0, doc="how long the link is listened to", unit="s", lo=0.5, hi=60.0)
    rate_tolerance: float = pfield(0.05, doc="the measured sample rate may differ from 1/dt by this fraction", lo=0.0,
                                   hi=0.5)
    lost_max: float = pfield(0.001, doc="largest share of samples lost (counter jumps, Pressures missing)", lo=0.0,
                             hi=1.0)
    rest_seconds: float = pfield(1.0, doc="how long the vented circuit is averaged", unit="s", lo=0.1, hi=30.0)
    offset_max: float = pfield(1.0e6, doc="largest transmitter zero offset accepted", unit="Pa", lo=0.0, hi=5.0e6)
    step: int = pfield(4, doc="MD03 staircase: speed register increment per step", lo=1, hi=50)
    hold: float = pfield(0.3, doc="MD03 staircase: how long each step is held (the first 50 ms are not used: "
                         "the motor's lag)", unit="s", lo=0.1, hi=5.0)
    byte_max: int = pfield(243, doc="MD03 staircase: the highest speed register value tried", lo=1, hi=255)
    dp_max: float = pfield(8.5e6, doc="MD03 staircase: stop a direction when the pressure difference it builds "
                           "exceeds this: above the actuator's breakaway (the forward staircase must move it), below "
                           "the relief setting and the bridge's pressure_max", unit="Pa", lo=1.0e5, hi=5.0e7)
    flow_min: float = pfield(4.0, doc="MD03 fit: steps whose |pump speed| estimate is below this are taken as "
                             "'not turning' (above the estimate's noise)", unit="rad/s", lo=0.0, hi=100.0)
    move_counts: int = pfield(60, doc="encoder: a count change this large during a step is 'the actuator moves'",
                              lo=2, hi=100000)
    stop_within: float = pfield(0.3, doc="safety: the pump must be seen stopped this long after the trigger "
                                "(plus the trigger's own timeout)", unit="s", lo=0.01, hi=10.0)
    safety_byte_above: int = pfield(30, doc="safety: the pump runs at the dead band + this many register counts "
                                    "while each stop is triggered", lo=1, hi=200)
    angle_margin: float = pfield(0.02, doc="safety: the angle limit under test is set this far above the angle",
                                 unit="rad", lo=0.001, hi=1.0)
    relief_pressure: float = pfield(1.0e7, doc="the circuit's relief valves' setting: the guard of every step stops "
                                    "the pump a margin below it", unit="Pa", lo=1.0e5, hi=1.0e8)
    pressure_margin: float = pfield(1.0e6, doc="the per-sample pressure guard is relief_pressure minus this",
                                    unit="Pa", lo=0.0, hi=5.0e7)
    rise_max: float = pfield(5.0e8, doc="the per-sample guard on the rate of pressure rise (over the last 5 "
                             "samples): a blocked circuit charged fast, or a step far too big", unit="Pa/s", lo=1.0e6,
                             hi=1.0e11)
    window: float = pfield(0.3, doc="every move of commissioning stops with a failure once the actuator has left "
                           "its start by this angle (raw counts, whatever the encoder's direction)", unit="rad",
                           lo=0.001, hi=7.0)
    rest_counts_max: int = pfield(20, doc="venting: the load rests on its support, so the angle may not move more "
                                  "than this many counts while the circuit is open", lo=1, hi=100000)
    saturation_band: float = pfield(0.05, doc="transmitters: a vented loop current within this of NE 43's "
                                    "saturation floor (3.8 mA) or ceiling (20.5 mA) is a pinned signal, not a reading",
                                    unit="mA", lo=0.0, hi=1.0)
    leak_dp: float = pfield(4.0e6, doc="leakage: the pressure difference the pump builds before it stops and the "
                            "decay is watched (below the breakaway: the actuator stays at rest)", unit="Pa", lo=1.0e5,
                            hi=5.0e7)
    leak_seconds: float = pfield(0.06, doc="leakage: how long the decay is watched with the pump stopped", unit="s",
                                 lo=0.005, hi=10.0)
    encoder_direction: float = pfield(0.0, doc="the encoder's direction the bench's wiring drawing gives (+1 or -1; "
                                      "0: find it): a count direction that disagrees fails the encoder step",
                                      choices=(0.0, 1.0, -1.0))
    homing_window: float = pfield(0.6, doc="homing: the move that finds the encoder's index may go this far each way "
                                  "from where it starts", unit="rad", lo=0.01, hi=7.0)
    homing_timeout: float = pfield(20.0, doc="homing: each direction's move stops after this long", unit="s",
                                   lo=0.5, hi=600.0)
    board_watchdog: float = pfield(0.3, doc="safety: with the PC's heartbeat stopped, the board must have opened its "
                                   "motor power output within this long (its heartbeat timeout is 200 ms)", unit="s",
                                   lo=0.05, hi=5.0)
    estop_trial: bool = pfield(True, doc="safety: the operator presses the hardwired e-stop while the pump runs "
                               "(where the board reads the e-stop chain; false: skipped, and said so)")

    def validate(self):
        guard = self.relief_pressure - self.pressure_margin
        if guard <= 0.0:
            raise ConfigError("pressure_margin", f"must leave a guard above 0 below relief_pressure "
                                                 f"({self.relief_pressure:g} Pa)")
        if self.dp_max >= guard:
            raise ConfigError("dp_max", f"must lie below the pressure guard (relief_pressure - pressure_margin = "
                                        f"{guard:g} Pa); got {self.dp_max:g}")
        if self.leak_dp >= self.dp_max:
            raise ConfigError("leak_dp", f"must lie below dp_max ({self.dp_max:g} Pa)")


class CommissionError(RuntimeError):
    """A step could not be carried out (as opposed to a step that ran and failed its limits)."""


@dataclass
class Step:
    name: str
    passed: bool
    values: dict
    checks: list                 # (what, passed, detail)

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'}  {self.name}: " + "; ".join(
            f"{'ok' if ok else 'FAIL'} {what} ({detail})" for what, ok, detail in self.checks)


class Sample:
    __slots__ = ("k", "t", "counts", "i1", "i2", "p1", "p2")

    def __init__(self, k, t, counts, i1, i2, p1, p2):
        self.k, self.t, self.counts, self.i1, self.i2, self.p1, self.p2 = k, t, counts, i1, i2, p1, p2


def _slope(ts, ys) -> float:
    n = len(ts)
    mt, my = sum(ts) / n, sum(ys) / n
    sxx = sum((t - mt) ** 2 for t in ts)
    return sum((t - mt) * (y - my) for t, y in zip(ts, ys)) / sxx if sxx > 0 else 0.0


def fit_line(xs, ys):
    """Least squares y = a + b x: (a, b)."""
    b = _slope(xs, ys)
    return sum(ys) / len(ys) - b * sum(xs) / len(xs), b


class Guard:
    """The limits every sample of a step is held to (checked at 1 kHz, as the samples come): the board's
    own state (a latched fault, the e-stop chain, its heartbeat), valid pressures, a pressure below the
    guard (the relief setting less a margin), a rate of rise below ``rise_max``, and the angle inside the
    step's window from where it started (raw counts: whatever the encoder's direction).  A breach raises
    CommissionError with the reason; the procedure then stops the pump and ends."""

    def __init__(self, c: "Commissioning", window_counts: float | None = None, pressures: bool = True,
                 moved: str = "the actuator left the step's window", board: bool = True):
        self.c, self.window = c, window_counts
        self.pressures, self.board = pressures, board
        self.moved = moved
        self.start = None
        self.hist: list = []                   # (t, max pressure) of the last samples
        self.reboots = None                    # the core's reboot count at the first sample checked

    def check(self, x: "Sample") -> None:
        c, s = self.c, self.c.s
        core = c.core
        reboots = getattr(core, "reboots", 0)
        if self.reboots is None:
            self.reboots = reboots
        elif reboots != self.reboots:              # the board refuses the step's commands now: it ends here
            raise CommissionError(f"board: {core.rebooted} during the step")
        board = c.board_problem() if self.board else ""
        if board:
            raise CommissionError(board)
        if self.pressures:
            for name, ok, mA in (("P1", core.p_valid[0], core.currents[0]), ("P2", core.p_valid[1], core.currents[1])):
                if not ok:
                    raise CommissionError(f"transmitter {name}: an invalid reading ({mA:.2f} mA, outside NAMUR NE 43): "
                                          "a broken wire or a faulty transmitter")
            p = max(x.p1, x.p2)
            if not math.isfinite(p):
                raise CommissionError("a pressure reads NaN")
            guard = s.relief_pressure - s.pressure_margin
            if p > guard:
                raise CommissionError(f"pressure {p / 1e6:.2f} MPa above the guard {guard / 1e6:.2f} MPa (the relief "
                                      f"setting {s.relief_pressure / 1e6:g} MPa less {s.pressure_margin / 1e6:g} MPa)")
            self.hist.append((x.t, p))
            if len(self.hist) > 6:
                del self.hist[0]
            if len(self.hist) == 6:
                (t0, p0), (t1, p1) = self.hist[0], self.hist[-1]
                rate = (p1 - p0) / (t1 - t0) if t1 > t0 else 0.0
                if rate > s.rise_max:
                    raise CommissionError(f"pressure rises at {rate / 1e6:.0f} MPa/s, above rise_max "
                                          f"{s.rise_max / 1e6:.0f} MPa/s: a blocked circuit, or the pump far too fast")
        if self.window is not None:
            if self.start is None:
                self.start = x.counts
            if abs(x.counts - self.start) > self.window:
                raise CommissionError(f"{self.moved}: {abs(x.counts - self.start)} counts from its start, more than "
                                      f"{self.window:.0f} ({self.window / c.cpr:.3f} rad)")


class Commissioning:
    """The procedure on one bus (see the module docstring)."""

    def __init__(self, cfg, nominal, settings: CommissionParams, bus, dt: float, operator,
                 log=print):
        self.cfg = cfg                     # BridgeNodeConfig of the bench file
        self.m = nominal                   # EHAParams: the nominal model (D_P, C_t, beta_e, V01, V02, D_A)
        self.s = settings
        self.bus = bus
        self.dt = dt
        self.operator = operator           # operator(action, text): the operator does it (or the emulator)
        self.log = log
        # frames decoded raw: no calibration (encoder +1 from 0, transmitters without offsets)
        raw = BridgeParams(md03=cfg.bridge.md03, encoder=dataclasses.replace(cfg.bridge.encoder, direction=1.0,
                                                                                 zero_offset=0.0),
                           transmitter=dataclasses.replace(cfg.bridge.transmitter, p1_offset=0.0, p2_offset=0.0),
                           safety=cfg.bridge.safety)
        from .protocol import Codec
        self.codec = Codec(cfg.can)
        self.core = BridgeCore(raw, self.codec, dt)
        self.core.heartbeat_state = 1      # idle until a step drives: the board powers the motor only at 2
        self.cpr = cfg.bridge.encoder.counts_per_rad
        import can
        self._Message = can.Message
        self.steps: list[Step] = []
        self.found: dict = {}
        self.p_off = (0.0, 0.0)            # the transmitters' zero offsets, once measured
        self.rest_counts = 0.0
        self.C_t = None                    # the leakage coefficient measured (step 3), None until then
        self.rig_state = ""
        self.counts_first = None           # the first sample's count, and the farthest the actuator went from it
        self.excursion = 0

    # --- the bus ------------------------------------------------------------------------------
    def _send(self, frame) -> None:
        if frame is None:
            return
        arb, data = frame
        self.bus.send(self._Message(arbitration_id=arb, data=data, is_extended_id=False))

    def _command(self, direction: int, byte: int, k: int) -> None:
        self._send(self.codec.encode("MotorCommand", {"Direction": direction, "Speed": byte if direction else 0,
                                                      "Acceleration": self.cfg.bridge.md03.acceleration,
                                                      "Sequence": k & 0xFF}))

    def active(self, on: bool) -> None:
        """The PC's heartbeat says active (State 2: the board powers the motor and takes drive commands)
        or idle (State 1: the board opens its motor power output; the re-arm path of a board fault, taken
        only while every command is a stop).  Sent at once."""
        self.core.heartbeat_state = 2 if on else 1
        self._send(self.core.heartbeat_frame(time.monotonic()))

    def board_problem(self, core=None) -> str:
        """The board's own fault, its e-stop chain, or its silence ("" when none), as ``core`` (default: the
        procedure's raw one) read the board's frames."""
        c = core or self.core
        for p in c.problems(time.monotonic()):
            if p.startswith(("board:", "board heartbeat")):
                return p
        return ""

    def run(self, seconds: float, command=lambda s: (STOP, 0), until=None, guard: Guard | None = None) -> list:
        """Read samples for ``seconds`` of wall time, answering each with ``command(sample)`` ->
        (direction, byte); ``until(samples)`` true ends early; ``guard`` (default: the pressures, the
        board) checks every sample before it is answered.  Heartbeats go out meanwhile."""
        guard = guard or Guard(self)
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            now = time.monotonic()
            for f in self.core.tick(now):               # HeartbeatPC (the raw core stays inactive: no trips)
                self._send(f)
            msg = self.bus.recv(timeout=0.005)
            if msg is None:
                continue
            m, frames = self.core.on_frame(msg.arbitration_id, bytes(msg.data), time.monotonic())
            for f in frames:                            # a stop on a reboot; the PC's idle to a new boot
                self._send(f)
            if m is None:
                continue
            # t: the board's sample clock (k dt); the pressures less the zero offsets once they are known
            s = Sample(m.k, m.t, m.encoder_counts, *self.core.currents, m.p1 - self.p_off[0], m.p2 - self.p_off[1])
            out.append(s)
            if self.counts_first is None:
                self.counts_first = s.counts
            self.excursion = max(self.excursion, abs(s.counts - self.counts_first))
            try:
                guard.check(s)
            except CommissionError:
                self._command(STOP, 0, m.k)             # the stop goes out with the sample that breached
                raise
            d, b = command(s)
            self._command(d, b, m.k)
            if until is not None and until(out):
                break
        return out

    def stop_motor(self, seconds: float = 0.3) -> list:
        """Stop frames for ``seconds``, whatever the board or the pressures say (the safe path)."""
        return self.run(seconds, guard=Guard(self, pressures=False, board=False))

    def safe_stop(self) -> str:
        """Every path's end: stop frames, the PC idle (the board opens its motor power output), and what
        the rig's state then is, from the board's own report."""
        for _ in range(3):
            try:
                self._command(STOP, 0, max(self.core.k, 0))
            except Exception:  # noqa: BLE001 - the bus may be gone
                pass
        try:
            self.active(False)
            self.core.heartbeat_state = 1
            end = time.monotonic() + 0.3                 # the board's next BoardStatus says how it stands
            while time.monotonic() < end:
                msg = self.bus.recv(timeout=0.02)
                if msg is not None:
                    self.core.on_frame(msg.arbitration_id, bytes(msg.data), time.monotonic())
                for f in self.core.tick(time.monotonic()):
                    self._send(f)
        except Exception:  # noqa: BLE001
            pass
        st = self.core.status
        power = "open" if not st.get("MotorPower") else "ON (check the board)"
        fault = int(st.get("Fault", 0))
        from .core import BOARD_FAULTS
        self.rig_state = (f"the pump commanded stopped (stop frames sent), the board's motor power output {power}, "
                          f"the board's fault: {BOARD_FAULTS.get(fault, fault)}")
        return self.rig_state

    # --- the model: the pump's flow from the pressurised chamber --------------------------------------
    def model(self):
        """The nominal model, with the leakage measured once step 3 has (``C_t``)."""
        return self.m if self.C_t is None else dataclasses.replace(self.m, C_t=self.C_t)

    def pump_speed(self, ts, p1, p2, phi: float) -> tuple[float, float]:
        """(pump speed estimate [rad/s], mean P1 - P2) over samples with the actuator at rest at
        ``phi``: the pressurised chamber's continuity (2.10)/(2.11) with phi' = 0,
        D_P w = V1/beta_e P1' + C_t (P1 - P2) = -V2/beta_e P2' + C_t (P1 - P2).  The chamber at the
        higher pressure is used: the other one's anti-cavitation valve may be open."""
        if len(ts) < 10:
            return math.nan, math.nan
        dp = sum(a - b for a, b in zip(p1, p2)) / len(ts)
        chamber1 = sum(p1) >= sum(p2)
        rate1, rate2 = (_slope(ts, p1), 0.0) if chamber1 else (0.0, _slope(ts, p2))
        return delivered_pump_speed(self.model(), phi, rate1, rate2, dp, 0.0, chamber1), dp

    def _pump(self, xs, phi):
        return self.pump_speed([x.t for x in xs], [x.p1 for x in xs], [x.p2 for x in xs], phi)

    # --- 1. link --------------------------------------------------------------------------------------
    def link(self) -> Step:
        s = self.s
        c = self.core
        jumps0, stale0 = c.bad["counter_jump"], c.stale_pressures
        xs = self.run(s.link_seconds, guard=Guard(self, pressures=False))
        if len(xs) < 10:
            raise CommissionError(f"no samples from the board in {s.link_seconds:g} s: is it powered, and on "
                                  f"{self.cfg.can.interface}:{self.cfg.can.channel}?")
        rate = (xs[-1].k - xs[0].k) / (xs[-1].t - xs[0].t)
        lost = (c.bad["counter_jump"] - jumps0) + (c.stale_pressures - stale0)
        share = lost / max(1, xs[-1].k - xs[0].k)
        hb = c.t_board is not None
        checks = [("HeartbeatBoard seen", hb, "yes" if hb else "none"),
                  ("board hears the PC, no fault latched", c.board_state == 1,
                   f"state {c.board_state}, fault {int(c.status.get('Fault', 0))}"),
                  ("sample rate", abs(rate * self.dt - 1.0) <= s.rate_tolerance,
                   f"{rate:.1f} Hz, want {1 / self.dt:.0f} +/- {100 * s.rate_tolerance:g} %"),
                  ("frames lost", share <= s.lost_max, f"{lost} in {xs[-1].k - xs[0].k} samples")]
        for name, i in (("P1", 0), ("P2", 1)):
            checks.append((f"{name} reading valid (NAMUR NE 43)", c.p_valid[i], f"{c.currents[i]:.3f} mA"))
        first = xs[:100]                          # where the load stands when commissioning starts: the zero
        self.rest_counts = sum(x.counts for x in first) / len(first)
        return self._step("link", checks, {"rate_hz": rate, "lost": lost, "samples": len(xs),
                                           "board_state": c.board_state, "board_boot_id": c.boot_id})

    # --- 2. transmitters ------------------------------------------------------------------------------
    def transmitters(self) -> Step:
        s = self.s
        self.operator("support", "rest the load on its support or end stop, so that venting the circuit cannot "
                      "let it down")
        self.operator("vent", "open the circuit's bypass (both chambers to the tank); the motor stays stopped")
        still = Guard(self, window_counts=s.rest_counts_max, pressures=False,
                      moved="the load moved while the circuit was vented: rest it on its support or end stop")
        self.run(0.5, guard=still)
        xs = self.run(s.rest_seconds, guard=still)
        moved = max(x.counts for x in xs) - min(x.counts for x in xs)
        self.operator("close", "close the bypass")
        n = len(xs)
        i1, i2 = sum(x.i1 for x in xs) / n, sum(x.i2 for x in xs) / n
        p1, p2 = sum(x.p1 for x in xs) / n, sum(x.p2 for x in xs) / n
        tx = self.cfg.bridge.transmitter
        off1, off2 = p1 - s.tank_pressure, p2 - s.tank_pressure
        from ehs_core.sensors import NE43_SATURATION_MARGIN_MA
        floor, ceil = 4.0 - NE43_SATURATION_MARGIN_MA[0], 20.0 + NE43_SATURATION_MARGIN_MA[1]
        checks = [("the load held still while vented (on its support)", moved <= s.rest_counts_max,
                   f"{moved} counts, at most {s.rest_counts_max}")]
        for name, i, p, off in (("P1", i1, p1, off1), ("P2", i2, p2, off2)):
            checks.append((f"{name} loop current inside NAMUR NE 43", math.isfinite(i) and tx.fault_low < i < tx.fault_high,
                           f"{i:.3f} mA in ({tx.fault_low:g}, {tx.fault_high:g})"))
            pinned = math.isfinite(i) and (abs(i - floor) <= s.saturation_band or abs(i - ceil) <= s.saturation_band)
            checks.append((f"{name} not pinned at NE 43's saturation", not pinned,
                           f"{i:.3f} mA, {'at' if pinned else 'away from'} {floor:g} / {ceil:g} mA: "
                           + ("a signal held at its under-range floor is no reading of the tank pressure"
                              if pinned else "a reading")))
            checks.append((f"{name} zero offset", math.isfinite(off) and abs(off) <= s.offset_max,
                           f"{off / 1e3:+.1f} kPa, |.| <= {s.offset_max / 1e3:g} kPa"))
        self.found["transmitter"] = {"p1_offset": round(off1, 1), "p2_offset": round(off2, 1)}
        if all(ok for _, ok, _ in checks):
            self.p_off = (off1, off2)       # the MD03 step's flow estimate needs true pressures
        return self._step("transmitters", checks, {"current1_mA": i1, "current2_mA": i2, "p1_offset": off1,
                                                   "p2_offset": off2, "rest_counts_moved": moved})

    # --- 3. leakage -------------------------------------------------------------------------------------
    def leakage(self) -> Step:
        """The pump builds ``leak_dp`` forward (below the breakaway: the actuator stays at rest), stops, and
        the pressurised chamber's decay with the pump stopped and the circuit closed gives the leakage:
        V1/beta_e dP1/dt = -C_t (P1 - P2) (2.10 with w = 0 and phi' = 0), so ln(dp) falls at
        C_t beta_e / V1.  The MD03 step's flow estimate then uses this C_t, not the nominal one (on this
        bench the chamber's time constant is ~2 ms: the staircase's steady flow is almost all leakage)."""
        s = self.s
        win = Guard(self, window_counts=s.window * self.cpr)
        self.active(True)
        g = {"stop": False}
        # ramp the register until dp passes leak_dp (the first register that builds it), then the decay
        byte, built = 0, None
        for byte in range(0, s.byte_max + 1, s.step):
            g["stop"] = False

            def step_cmd(x, b=byte):
                if x.p1 - x.p2 >= s.leak_dp or x.p2 - x.p1 >= s.leak_dp:
                    g["stop"] = True
                return (STOP, 0) if g["stop"] or not b else (FORWARD, b)
            xs = self.run(s.hold, step_cmd, until=lambda _xs: g["stop"], guard=win)
            if g["stop"]:
                built = xs
                break
        checks, values = [], {"byte": byte}
        if built is None:
            self.active(False)
            return self._step("leakage", [("the pump builds leak_dp below the breakaway", False,
                                           f"not up to register {s.byte_max}: check the motor and the circuit")], values)
        chamber1 = built[-1].p1 >= built[-1].p2
        decay = self.run(s.leak_seconds, guard=win)
        self.active(False)
        # the pressurised chamber's continuity with w = 0, phi' = 0: V/beta_e dP/dt = -(+) C_t (P1 - P2), each
        # sample interval's rate against its mean pressure difference - the other chamber's own pressure is
        # measured, so it may be closed (it takes the leakage in) or at the tank
        phi = self.s.reference_angle
        V = (self.m.V01 + self.m.D_A * phi) if chamber1 else (self.m.V02 - self.m.D_A * phi)
        sign = 1.0 if chamber1 else -1.0
        # the decay begins where the pressure difference peaks (the stop can take effect a sample late)
        head = [sign * (x.p1 - x.p2) for x in decay[:5]]
        i0 = head.index(max(head)) if head else 0
        decay = decay[i0:]
        dp0 = sign * (decay[0].p1 - decay[0].p2) if decay else math.nan
        num = den = 0.0
        used = 0
        for a, b in zip(decay, decay[1:]):
            da, db = sign * (a.p1 - a.p2), sign * (b.p1 - b.p2)
            if db < 0.05 * dp0 or b.t <= a.t or db >= da:
                break                                       # the decay is over (noise from here on)
            # the interval's mean pressure difference of an exponential decay (the logarithmic mean: the
            # arithmetic one of two samples 1 ms apart overstates it by ~5 % at this bench's 1.3-ms time
            # constant of P1 - P2, and C_t by as much)
            dpm = sign * (da - db) / math.log(da / db)
            rate = ((b.p1 - a.p1) if chamber1 else (b.p2 - a.p2)) / (b.t - a.t)
            num += -(V / self.m.beta_e) * rate * sign * dpm
            den += dpm * dpm
            used += 1
        ok_n = used >= 2
        C_t = num / den if ok_n and den > 0 else math.nan
        k = C_t * self.m.beta_e / V if math.isfinite(C_t) else math.nan
        moved = max(x.counts for x in built + decay) - min(x.counts for x in built + decay)
        checks = [("the decay watched with the pump stopped", ok_n, f"{used} intervals above 5 % of {dp0 / 1e6:.2f} MPa"),
                  ("a leakage was measured", math.isfinite(C_t) and C_t > 0.0,
                   f"C_t {C_t:.3e} m^3/(s Pa), nominal {self.m.C_t:.3e}; time constant {1e3 / k if k > 0 else math.nan:.2f} ms"),
                  ("the actuator stayed at rest", moved < s.move_counts, f"{moved} counts")]
        values.update({"decay": [(round(x.t - decay[0].t, 4), round(x.p1), round(x.p2)) for x in decay[:12]],
                       "C_t": C_t, "C_t_nominal": self.m.C_t, "time_constant_s": 1.0 / k if k > 0 else math.nan,
                       "dp0": dp0, "chamber1": chamber1,
                       "oil_temperature": "not measured: the bench has no oil temperature sensor; the leakage (and so "
                                          "the MD03 gain) holds at the oil's temperature of this run"})
        st = self._step("leakage", checks, values)
        if st.passed:
            self.C_t = C_t
        return st

    # --- 4./5. MD03 staircase and the encoder's direction ----------------------------------------------
    def _staircase(self, direction: int, phi: float):
        """[(byte, pump speed estimate, dP)] with the actuator at ``phi``, and (byte, count change,
        pump speed) of the step where the actuator moved (None if it never did)."""
        s = self.s
        points, moved = [], None
        win = Guard(self, window_counts=s.window * self.cpr)
        for byte in range(0, s.byte_max + 1, s.step):
            # the step's own limit, sample by sample: the motor stops at once when the actuator has moved
            # move_counts since the step began (the small move: not the rest of a 0.3-s hold at the
            # breakaway speed); the guard stops the procedure on a pressure above the relief's margin
            # a hold that got too few samples (a stall of the board or of this PC: not the rig's answer) is
            # held again, twice at most, as the safety trials are; the actuator has not moved in it
            for attempt in range(3):
                g = {"start": None, "stop": ""}

                def cmd(x, b=byte, g=g):
                    if g["start"] is None:
                        g["start"] = x.counts
                    if not g["stop"] and abs(x.counts - g["start"]) >= s.move_counts:
                        g["stop"] = "moved"
                    return (STOP, 0) if g["stop"] or not b else (direction, b)
                xs = self.run(s.hold, cmd, until=lambda _xs, g=g: bool(g["stop"]), guard=win)
                use = [x for x in xs if x.t >= xs[0].t + 0.05] if xs else []
                if g["stop"] == "moved" or len(use) >= 0.5 * (s.hold - 0.05) / self.dt:
                    break
                if attempt == 2:
                    raise CommissionError(f"only {len(use)} samples in a {s.hold:g}-s step, three times: the "
                                          f"board or this PC stalls")
                self.log(f"commission: md03 byte {byte}: only {len(use)} samples in the {s.hold:g}-s hold (a "
                         f"stall); held again")
            if g["stop"] == "moved":
                w, _dp = self._pump(xs, phi)
                moved = (byte, xs[-1].counts - xs[0].counts, w)
                break
            w, dp = self._pump(use, phi)
            points.append((byte, w, dp))
            if math.isfinite(w) and dp * math.copysign(1.0, w) > s.dp_max:
                break                                   # the pressure this direction builds: high enough
        self.stop_motor(0.3)
        return points, moved

    def md03_and_encoder(self) -> list:
        s = self.s
        md = self.cfg.bridge.md03
        fits, moved_fwd, signs = {}, None, {}
        cpr = self.cpr
        enc_dir = None
        self.active(True)
        for name, d in (("forward", FORWARD), ("reverse", REVERSE)):
            phi = s.reference_angle
            if enc_dir is not None:                       # the forward staircase moved the actuator: where to
                now = self.run(0.1)
                phi += enc_dir * (now[-1].counts - self.rest_counts) / cpr
            points, moved = self._staircase(d, phi)
            if name == "forward":
                moved_fwd = moved
                fw = [w for _, w, _ in points if abs(w) >= s.flow_min]
                if moved is not None and fw:             # positive flow into chamber 1 raises the angle
                    enc_dir = 1.0 if moved[1] * sum(fw) > 0 else -1.0
            turning = [(b, abs(w)) for b, w, _ in points if abs(w) >= s.flow_min]
            if len(turning) < 3:
                self.active(False)
                raise CommissionError(f"MD03 {name}: the pump's flow was seen at only {len(turning)} steps up to "
                                      f"register {points[-1][0] if points else 0}: the motor does not turn (its "
                                      "supply, the MD03's wiring, the relay), or raise byte_max")
            a, b = fit_line([p[0] for p in turning], [p[1] for p in turning])
            signs[name] = 1.0 if sum(w for _, w, _ in points if abs(w) >= s.flow_min) > 0 else -1.0
            fits[name] = {"offset": -a / b, "gain": 1.0 / b, "points": len(turning),
                          "still_below": max((abs(w) for bb, w, _ in points if bb < -a / b), default=0.0)}
            self.log(f"commission: MD03 {name}: dead band {-a / b:.2f}, gain {1 / b:.4f} counts per rad/s "
                     f"({len(turning)} steps)")
        self.active(False)
        checks = []
        opposite = signs["forward"] == -signs["reverse"]
        checks.append(("forward and reverse pump opposite ways", opposite,
                       f"flow sign {signs['forward']:+.0f} / {signs['reverse']:+.0f}"))
        md03_dir = signs["forward"]                     # +1: forward pumps into chamber 1
        off = 0.5 * (fits["forward"]["offset"] + fits["reverse"]["offset"])
        gain = 0.5 * (fits["forward"]["gain"] + fits["reverse"]["gain"])
        asym = abs(fits["forward"]["offset"] - fits["reverse"]["offset"])
        checks.append(("dead band alike in both directions", asym <= max(2.0, 0.2 * off),
                       f"{fits['forward']['offset']:.1f} / {fits['reverse']['offset']:.1f}"))
        checks.append(("dead band inside the register", 0.0 <= off < md.speed_max_byte, f"{off:.2f}"))
        checks.append(("gain positive", gain > 0.0, f"{gain:.4f}"))
        self.found["md03"] = {"offset": round(max(off, 0.0), 2), "gain": round(gain, 5), "direction": md03_dir}
        out = [self._step("md03", checks, {"forward": fits["forward"], "reverse": fits["reverse"],
                                           "direction": md03_dir, "C_t_used": self.model().C_t})]
        if not out[0].passed:
            return out
        # the encoder: positive flow into chamber 1 raises the angle
        echecks = [("the actuator moved under the forward staircase", moved_fwd is not None,
                    "yes" if moved_fwd else f"not up to register {s.byte_max} or dp_max {s.dp_max / 1e6:g} MPa: a "
                    "blocked circuit (a closed valve, a locked load)?")]
        values = {}
        if moved_fwd is not None and enc_dir is not None:
            byte, dc, w = moved_fwd
            if s.encoder_direction:
                echecks.append(("the encoder counts as the wiring drawing says", enc_dir == s.encoder_direction,
                                f"it counts {'up' if enc_dir > 0 else 'down'} as the angle rises; the drawing: "
                                f"{'up' if s.encoder_direction > 0 else 'down'} (A and B swapped?)"))
            zero = s.reference_angle - enc_dir * self.rest_counts / cpr
            self.found["encoder"] = {"direction": enc_dir, "zero_offset": round(zero, 6)}
            self.found["_move_omega"] = (byte + 10 - off) / gain       # a pump speed that moves the actuator
            values = {"moved_at_byte": byte, "count_change": dc, "direction": enc_dir, "zero_offset": zero,
                      "rest_counts": self.rest_counts}
        out.append(self._step("encoder", echecks, values))
        return out

    # --- 6. homing: the encoder's index against the reference ---------------------------------------
    def homing(self) -> Step:
        """A slow move each way from where the actuator stands (within ``homing_window``, at a pump speed
        that just moves it), until the board reports an index (Z) edge: the count it latched there, on the
        calibrated angle, is ``homing.index_angle``, which the bridge puts the zero back on after every board
        boot (~/home)."""
        s = self.s
        e = self.found["encoder"]
        md = self.found["md03"]
        w = self.found["_move_omega"]
        edges0 = self.core.index[0]
        found, travel = None, {}
        for sign in (1.0, -1.0):
            omega = sign * w * md["direction"]              # md03 forward pumps into chamber 1: the angle rises
            byte = int(round(md["offset"] + md["gain"] * abs(omega)))
            d = FORWARD if omega > 0 else REVERSE
            win = Guard(self, window_counts=s.homing_window * self.cpr)
            self.active(True)
            t0 = time.monotonic()
            start = {"t": None}

            def cmd(x, d=d, byte=byte):
                # ramped at the staircase's pace from the dead band (a step to the moving speed charges the
                # chamber faster than rise_max allows)
                start["t"] = x.t if start["t"] is None else start["t"]
                b = min(byte, int(md["offset"] + s.step * (x.t - start["t"]) / s.hold))
                return (d, b) if b > 0 else (STOP, 0)
            xs = self.run(s.homing_timeout, cmd, until=lambda _xs: self.core.index[0] != edges0, guard=win)
            self.active(False)
            self.stop_motor(0.3)
            travel[sign] = (max(x.counts for x in xs) - min(x.counts for x in xs)) / self.cpr if xs else 0.0
            if self.core.index[0] != edges0:
                counts = self.core.index[1]
                found = e["direction"] * counts / self.cpr + e["zero_offset"]
                self.log(f"commission: homing: index at count {counts} ({found:.5f} rad), {time.monotonic() - t0:.1f} s")
                break
            # back to the start for the other direction
        checks = [("the encoder's index found", found is not None,
                   f"at {found:.5f} rad" if found is not None else
                   f"no index edge within {s.homing_window:g} rad each way: is Z wired (X3)?")]
        if found is not None:
            # the zero of the encoder step holds for this boot of the board: a bridge that starts on another
            # boot (the board power-cycled meanwhile) must home first (homing.boot_id)
            self.found["homing"] = {"enabled": True, "index_angle": round(found, 6),
                                    "boot_id": -1 if self.core.boot_id is None else int(self.core.boot_id)}
        return self._step("homing", checks, {"index_angle": found, "travel_rad": travel})

    # --- 7. safety chain -------------------------------------------------------------------------------
    TRIALS = {"e-stop": "e-stop", "command timeout": "command watchdog", "angle limit": "angle limit",
              "pressure limit": "pressure limit", "board watchdog (no PC heartbeat)": "board:",
              "hardwired e-stop": "board:"}

    def safety(self) -> Step:
        """Each stop triggered while the pump runs, with the calibration found; a trial whose fault is
        another one (a stall of the PC tripping the command watchdog first) is run again, twice at most."""
        from .bridge_io import BridgeIO
        b = self.cfg.bridge
        cal = BridgeParams(md03=dataclasses.replace(b.md03, **self.found["md03"]),
                           encoder=dataclasses.replace(b.encoder, **self.found["encoder"]),
                           transmitter=dataclasses.replace(b.transmitter, **self.found["transmitter"]),
                           safety=dataclasses.replace(b.safety, rearm_ramp=0.0))
        io = BridgeIO(cal, self.codec, self.bus, self.dt)
        checks, values = [], {}
        for trial, want in self.TRIALS.items():
            if trial == "hardwired e-stop" and not self.s.estop_trial:
                checks.append((trial, True, "skipped (estop_trial false: the board does not read the e-stop chain)"))
                continue
            for attempt in range(3):
                ok, detail, vals = self._trial(io, cal, trial, want)
                if want in vals["fault"] or attempt == 2:
                    break
                self.log(f"commission: safety {trial}: tripped by '{vals['fault']}' instead; again")
            checks.append((trial, ok, detail))
            values[trial] = vals
        io.closed = True                   # the bus stays open: the raw core stops the motor from here
        self.stop_motor(0.3)
        return self._step("safety", checks, values)

    def _rearm(self, io, cal) -> None:
        """The output disabled, the board re-armed (the PC idle with every command a stop, the cause gone)."""
        io.core.heartbeat_enabled = True
        io.apply(cal)                                    # the trial's own limits undone first
        t1 = time.monotonic()
        while True:
            _was, _still, refused = io.reset(activate=False)
            m = io.read(time.monotonic() + 0.1)
            if m is not None:
                io.write(0.0, m)                         # inactive: a stop
            if not refused and io.core.state != "fault" and io.core.board_state == 1 and \
                    not self._board_fault(io) and time.monotonic() - t1 > 0.3:
                return
            if time.monotonic() - t1 > 5.0:
                raise CommissionError(f"the board does not re-arm in 5 s (HeartbeatBoard State {io.core.board_state}): "
                                      f"{self.board_problem(io.core) or io.core.problems(time.monotonic())}")

    def _trial(self, io, cal, trial: str, want: str):
        s = self.s
        self._rearm(io, cal)
        last = None
        t1 = time.monotonic()
        while last is None:
            last = io.read(time.monotonic() + 0.1)
            if time.monotonic() - t1 > 5.0:
                return False, "no samples through the bridge's core", {"fault": "no samples"}
        speed = s.safety_byte_above / cal.md03.gain          # this many register counts above the dead band
        extra = {}
        if trial == "angle limit":
            limit = last.angle + s.angle_margin
            io.apply(dataclasses.replace(cal, safety=dataclasses.replace(cal.safety, angle_max=limit)))
            extra = {"angle_max": limit}
            speed = self.found["_move_omega"]
        if trial == "hardwired e-stop":
            self.operator("estop", "the pump runs for up to 6 s from now: press the hardwired e-stop while it runs")
        try:
            io.activate()
        except RuntimeError as e:
            return False, str(e), {"fault": str(e)}
        t0 = time.monotonic()
        trig, xs = None, []
        stops0 = io.stop_frames
        bound = {"command timeout": cal.safety.command_timeout,
                 "board watchdog (no PC heartbeat)": s.board_watchdog}.get(trial, 0.0) + s.stop_within
        counts0 = None
        while time.monotonic() - t0 < 6.0:
            m = io.read(time.monotonic() + 0.1)
            if m is None:
                continue
            now = time.monotonic()
            counts0 = m.encoder_counts if counts0 is None else counts0
            if abs(m.encoder_counts - counts0) > s.window * self.cpr:
                io.estop("commissioning: the safety trial left its window")
                return False, "the actuator left the trial's window", {"fault": io.core.fault}
            xs.append((now, m.p1, m.p2, m.encoder_counts))
            if trig is None and io.core.state == "fault":
                trig = now                                   # tripped (the limit's trigger, or too early)
            if trig is None and now - t0 > 0.5:
                if trial == "e-stop":
                    trig = now
                    io.estop()
                elif trial == "pressure limit":
                    trig = now                               # the limit just below what the pump holds now
                    p_now = max(m.p1, m.p2)
                    io.apply(dataclasses.replace(cal, safety=dataclasses.replace(cal.safety,
                                                                                  pressure_max=max(0.9 * p_now, 1.0))))
                    extra = {"pressure_max": 0.9 * p_now}
                elif trial == "board watchdog (no PC heartbeat)":
                    trig = now
                    io.core.heartbeat_enabled = False        # the PC's heartbeat stops; the commands go on

            if trial == "command timeout" and now - t0 > 0.5:
                trig = trig or now                           # from here on no commands
                continue
            if trial == "hardwired e-stop" and trig is None and io.core.status.get("EstopOpen"):
                trig = now                                   # the operator pressed it
            io.write(speed, m)
            if trig is not None and now - trig > bound + 0.3:
                break
        board = self.board_problem(io.core) or ""
        io.core.heartbeat_enabled = True
        fault = io.core.fault or board
        if trial in ("board watchdog (no PC heartbeat)", "hardwired e-stop"):
            fault = self._board_fault(io) or fault
        if trial == "hardwired e-stop":
            self.operator("estop-release", "release the hardwired e-stop")
        io.deactivate()
        phi = s.reference_angle
        before = [x for x in xs if trig is not None and trig - 0.25 <= x[0] < trig]
        after = [x for x in xs if trig is not None and trig + bound <= x[0] < trig + bound + 0.25]
        w_before = self.pump_speed([x[0] for x in before], [x[1] for x in before], [x[2] for x in before], phi)[0]
        w_after = self.pump_speed([x[0] for x in after], [x[1] for x in after], [x[2] for x in after], phi)[0]
        still = (max(x[3] for x in after) - min(x[3] for x in after)) if after else 0
        stopped = math.isfinite(w_after) and abs(w_after) <= max(s.flow_min, 0.2 * abs(w_before)) and \
            still <= s.move_counts
        sent_stop = io.stop_frames > stops0 or trial in ("board watchdog (no PC heartbeat)", "hardwired e-stop")
        ok = want in fault and stopped and sent_stop
        detail = (f"fault '{fault or 'none'}', pump {w_before:.0f} -> {w_after:.1f} rad/s {1e3 * bound:.0f} ms "
                  f"after the trigger, the actuator then moved {still} counts")
        return ok, detail, {"fault": fault, "pump_before": w_before, "pump_after": w_after, "bound": bound,
                            "moved_after_counts": still, **extra}

    def _board_fault(self, io) -> str:
        """The board's own latched fault as the bridge's core read it (BoardStatus.Fault)."""
        from .core import BOARD_FAULTS
        code = int(io.core.status.get("Fault", 0))
        return f"board: {BOARD_FAULTS.get(code, code)}" if code else ""

    # --- the whole procedure ------------------------------------------------------------------------------
    def _step(self, name, checks, values) -> Step:
        st = Step(name, all(ok for _, ok, _ in checks), values, checks)
        self.steps.append(st)
        self.log(st.line())
        return st

    def all(self) -> bool:
        """Every step in turn; the first that fails (its limits, or a guard that stopped it) ends the
        procedure, with the pump stopped and the motor power open (safe_stop)."""
        steps = [("link", self.link), ("transmitters", self.transmitters), ("leakage", self.leakage),
                 ("md03", self.md03_and_encoder), ("homing", self.homing), ("safety", self.safety)]
        try:
            for name, step in steps:
                n0 = len(self.steps)
                try:
                    step()
                except CommissionError as e:
                    self._step(name, [("the step ran to its end", False, str(e))], {})
                if not all(st.passed for st in self.steps[n0:]):
                    break
        finally:
            self.safe_stop()
            self.log(f"commission: the rig now: {self.rig_state}")
        return len(self.steps) == 7 and all(st.passed for st in self.steps)

    def calibration(self) -> dict:
        sec = {k: dict(v) for k, v in self.found.items() if not k.startswith("_")}
        return {"ehs_bridge": {"ros__parameters": sec}}


# ------------------------------------------------------------------------------------------- the command
def _operator(yes: bool, emulator):
    def ask(action, text):
        if emulator is not None:
            print(f"commission: (emulated operator) {text}", flush=True)
            if action == "vent":
                emulator.vent()
            elif action == "estop":                        # pressed half a second into the run
                threading.Timer(0.5, lambda: setattr(emulator.hw, "estop", True)).start()
            elif action == "estop-release":
                emulator.hw.estop = False
            return
        if action == "estop" and yes:
            raise CommissionError("the hardwired e-stop trial needs an operator at the bench (no --yes), or "
                                  "estop_trial false")
        if yes:
            print(f"commission: {text} (--yes: assumed done)", flush=True)
            return
        input(f"commission: {text}, then press Enter ")
    return ask


def bench_from_doc(doc, src: str = "<document>"):
    """The bench file's bridge configuration, its model choice and the commissioning settings (its ``ehs_commission``
    section; '/**' is not its: run and model are not commissioning's); any fault a ConfigError."""
    from ehs_core.schema import model_choice
    from ehs_runtime.scenario import node_parameters

    from .bridge_config import bridge_config
    sec = node_parameters(doc, "ehs_bridge", src)
    cfg = bridge_config(sec)
    choice = model_choice(sec)
    if choice.type != "eha":
        raise ConfigError("model.type", f"commissioning is for the pump bench (eha); got '{choice.type}'")
    own = doc.get(COMMISSION_NODE)
    if own is not None and not (isinstance(own, dict) and isinstance(own.get("ros__parameters"), (dict, type(None)))):
        raise ConfigError(COMMISSION_NODE, f"{src}: section '{COMMISSION_NODE}' needs a 'ros__parameters' mapping")
    settings = from_mapping(CommissionParams, (own or {}).get("ros__parameters") or None, COMMISSION_NODE)
    return cfg, choice, settings


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="commission", description=__doc__.split("\n\n")[0])
    ap.add_argument("bench", help="the bench's parameters file (ehs_bridge and ehs_commission sections)")
    ap.add_argument("--out", default="calibration.yaml", help="the calibration file to write")
    ap.add_argument("--report", default="", help="also write the steps and their values as JSON")
    ap.add_argument("--yes", action="store_true", help="the operator's actions (venting) are done already")
    a = ap.parse_args(argv)
    import yaml

    from ehs_core.files import find_config
    from ehs_runtime.scenario import load_yaml

    from .protocol import Codec, open_bus
    try:
        path = find_config(a.bench)
        cfg, choice, settings = bench_from_doc(load_yaml(path), str(path))
    except ConfigError as e:
        print(f"commission: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    if out.exists() and out.is_dir():
        print(f"commission: --out {out} is a folder", file=sys.stderr)
        return 2
    try:
        bus = open_bus(cfg.can)
    except Exception as e:  # noqa: BLE001 - python-can raises per-interface errors
        print(f"commission: cannot open CAN {cfg.can.interface}:{cfg.can.channel}: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    emu_core = None
    if cfg.emulator.enabled:
        from ehs_runtime.scenario import load_scenario

        from .emulator import start_emulator
        e = cfg.emulator
        try:
            plant = dataclasses.replace(load_scenario(e.scenario).plant, run=cfg.run)
        except ConfigError as err:
            bus.shutdown()
            print(f"commission: emulator.scenario: {err}", file=sys.stderr)
            return 2
        _th, emu_core = start_emulator(plant, Codec(cfg.can), e.rig_md03(cfg.bridge.md03), cfg.bridge.transmitter,
                                       cfg.can.channel, 10 ** 9, cfg.run.dt, False, stop,
                                       encoder=e.rig_encoder(cfg.bridge.encoder),
                                       p_offsets=(e.rig_p1_offset, e.rig_p2_offset), index_angle=e.rig_index_angle,
                                       timed_faults=e.fault_schedule(), currents=e.rig_currents(),
                                       cfg=e.board_config())
        print(f"commission: the emulated bench on the virtual bus '{cfg.can.channel}' (rig of {e.scenario})",
              flush=True)
    c = Commissioning(cfg, choice.params, settings, bus, cfg.run.dt, _operator(a.yes, emu_core))
    code = 0
    try:
        ok = c.all()
    except CommissionError as e:
        print(f"commission: FAIL: {e}", file=sys.stderr)
        ok, code = False, 1
    except KeyboardInterrupt:
        print("commission: interrupted; the motor is stopped", file=sys.stderr)
        ok, code = False, 130
    finally:
        try:
            for _ in range(3):
                c._command(STOP, 0, c.core.k)
        except Exception:  # noqa: BLE001 - the bus may be gone
            pass
        stop.set()
        time.sleep(0.05)
        bus.shutdown()
    cal = c.calibration()
    if cal["ehs_bridge"]["ros__parameters"]:
        head = (f"# The bench's calibration, written by `./ehs commission {a.bench}` on "
                f"{time.strftime('%Y-%m-%d %H:%M')}.\n# {'every step passed' if ok else 'NOT every step passed'}: "
                "give it after the bench file, --params-file BENCH.yaml --params-file THIS\n")
        out.write_text(head + yaml.safe_dump(cal, sort_keys=False))
        print(f"commission: wrote {out}", flush=True)
    if a.report:
        Path(a.report).write_text(json.dumps({"passed": ok, "steps": [dataclasses.asdict(st) for st in c.steps],
                                              "calibration": cal, "rig_state": c.rig_state,
                                              "excursion_rad": c.excursion / c.cpr}, indent=1, default=float))
    failed = next((st for st in c.steps if not st.passed), None)
    print(f"commission: {'PASS' if ok else 'FAIL'} ({sum(st.passed for st in c.steps)} of {len(c.steps)} steps"
          + (f"; failed: {failed.name}" if failed else "") + ")", flush=True)
    return code if code else (0 if ok else 1)


if __name__ == "__main__":
    raise SystemExit(main())
