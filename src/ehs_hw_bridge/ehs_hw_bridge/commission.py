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
    dp_max: float = pfield(9.0e6, doc="MD03 staircase: stop a direction when the pressure difference it builds "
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
        import can
        self._Message = can.Message
        self.steps: list[Step] = []
        self.found: dict = {}
        self.p_off = (0.0, 0.0)            # the transmitters' zero offsets, once measured
        self.rest_counts = 0.0

    # --- the bus ------------------------------------------------------------------------------
    def _send(self, frame) -> None:
        arb, data = frame
        self.bus.send(self._Message(arbitration_id=arb, data=data, is_extended_id=False))

    def _command(self, direction: int, byte: int, k: int) -> None:
        self._send(self.codec.encode("MotorCommand", {"Direction": direction, "Speed": byte if direction else 0,
                                                      "Acceleration": self.cfg.bridge.md03.acceleration,
                                                      "Sequence": k & 0xFF}))

    def run(self, seconds: float, command=lambda s: (STOP, 0), until=None) -> list:
        """Read samples for ``seconds`` of wall time, answering each with ``command(sample)`` ->
        (direction, byte); ``until(samples)`` true ends early.  Heartbeats go out meanwhile."""
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            now = time.monotonic()
            for f in self.core.tick(now):               # HeartbeatPC (the raw core stays inactive: no trips)
                self._send(f)
            msg = self.bus.recv(timeout=0.005)
            if msg is None:
                continue
            m, _ = self.core.on_frame(msg.arbitration_id, bytes(msg.data), time.monotonic())
            if m is None:
                continue
            # t: the board's sample clock (k dt); the pressures less the zero offsets once they are known
            s = Sample(m.k, m.t, m.encoder_counts, *self.core.currents, m.p1 - self.p_off[0], m.p2 - self.p_off[1])
            out.append(s)
            d, b = command(s)
            self._command(d, b, m.k)
            if until is not None and until(out):
                break
        return out

    def stop_motor(self, seconds: float = 0.3) -> list:
        return self.run(seconds)

    # --- the model: the pump's flow from the pressurised chamber --------------------------------------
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
        return delivered_pump_speed(self.m, phi, rate1, rate2, dp, 0.0, chamber1), dp

    def _pump(self, xs, phi):
        return self.pump_speed([x.t for x in xs], [x.p1 for x in xs], [x.p2 for x in xs], phi)

    # --- 1. link --------------------------------------------------------------------------------------
    def link(self) -> Step:
        s = self.s
        c = self.core
        jumps0, stale0 = c.bad["counter_jump"], c.stale_pressures
        xs = self.run(s.link_seconds)
        if len(xs) < 10:
            raise CommissionError(f"no samples from the board in {s.link_seconds:g} s: is it powered, and on "
                                  f"{self.cfg.can.interface}:{self.cfg.can.channel}?")
        rate = (xs[-1].k - xs[0].k) / (xs[-1].t - xs[0].t)
        lost = (c.bad["counter_jump"] - jumps0) + (c.stale_pressures - stale0)
        share = lost / max(1, xs[-1].k - xs[0].k)
        hb = c.t_board is not None
        checks = [("HeartbeatBoard seen", hb, "yes" if hb else "none"),
                  ("board not in its fault state", c.board_state != 3, f"state {c.board_state}"),
                  ("sample rate", abs(rate * self.dt - 1.0) <= s.rate_tolerance,
                   f"{rate:.1f} Hz, want {1 / self.dt:.0f} +/- {100 * s.rate_tolerance:g} %"),
                  ("frames lost", share <= s.lost_max, f"{lost} in {xs[-1].k - xs[0].k} samples")]
        first = xs[:100]                          # where the load stands when commissioning starts: the zero
        self.rest_counts = sum(x.counts for x in first) / len(first)
        return self._step("link", checks, {"rate_hz": rate, "lost": lost, "samples": len(xs),
                                           "board_state": c.board_state})

    # --- 2. transmitters ------------------------------------------------------------------------------
    def transmitters(self) -> Step:
        s = self.s
        self.operator("vent", "open the circuit's bypass (both chambers to the tank); the motor stays stopped")
        self.run(0.5)
        xs = self.run(s.rest_seconds)
        self.operator("close", "close the bypass")
        n = len(xs)
        i1, i2 = sum(x.i1 for x in xs) / n, sum(x.i2 for x in xs) / n
        p1, p2 = sum(x.p1 for x in xs) / n, sum(x.p2 for x in xs) / n
        tx = self.cfg.bridge.transmitter
        off1, off2 = p1 - s.tank_pressure, p2 - s.tank_pressure
        checks = []
        for name, i, p, off in (("P1", i1, p1, off1), ("P2", i2, p2, off2)):
            checks.append((f"{name} loop current inside NAMUR NE 43", tx.fault_low < i < tx.fault_high,
                           f"{i:.3f} mA in ({tx.fault_low:g}, {tx.fault_high:g})"))
            checks.append((f"{name} zero offset", math.isfinite(off) and abs(off) <= s.offset_max,
                           f"{off / 1e3:+.1f} kPa, |.| <= {s.offset_max / 1e3:g} kPa"))
        self.found["transmitter"] = {"p1_offset": round(off1, 1), "p2_offset": round(off2, 1)}
        if all(ok for _, ok, _ in checks):
            self.p_off = (off1, off2)       # the MD03 step's flow estimate needs true pressures
        return self._step("transmitters", checks, {"current1_mA": i1, "current2_mA": i2, "p1_offset": off1,
                                                   "p2_offset": off2})

    # --- 3./4. MD03 staircase and the encoder's direction ----------------------------------------------
    def _staircase(self, direction: int, phi: float):
        """[(byte, pump speed estimate, dP)] with the actuator at ``phi``, and (byte, count change,
        pump speed) of the step where the actuator moved (None if it never did)."""
        s = self.s
        p_max = self.cfg.bridge.safety.pressure_max
        points, moved = [], None
        for byte in range(0, s.byte_max + 1, s.step):
            # the step's own guard, sample by sample: the motor stops at once when the actuator has moved
            # move_counts since the step began (the small move: not the rest of a 0.3-s hold at the
            # breakaway speed) or a pressure passes the bridge's pressure_max
            g = {"start": None, "stop": ""}

            def cmd(x, b=byte):
                if g["start"] is None:
                    g["start"] = x.counts
                if not g["stop"] and abs(x.counts - g["start"]) >= s.move_counts:
                    g["stop"] = "moved"
                if not g["stop"] and max(x.p1, x.p2) > p_max:
                    g["stop"] = f"pressure {max(x.p1, x.p2) / 1e6:.2f} MPa above pressure_max"
                return (STOP, 0) if g["stop"] or not b else (direction, b)
            xs = self.run(s.hold, cmd, until=lambda _xs: bool(g["stop"]))
            if g["stop"].startswith("pressure"):
                self.stop_motor(0.3)
                raise CommissionError(f"MD03 staircase at register {byte}: {g['stop']} (dp_max above the relief?)")
            if g["stop"] == "moved":
                w, _dp = self._pump(xs, phi)
                moved = (byte, xs[-1].counts - xs[0].counts, w)
                break
            use = [x for x in xs if x.t >= xs[0].t + 0.05] if xs else []
            if len(use) < 0.5 * (s.hold - 0.05) / self.dt:
                raise CommissionError(f"only {len(use)} samples in a {s.hold:g}-s step: the board or this PC stalls")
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
        cpr = self.cfg.bridge.encoder.counts_per_rad
        enc_dir = None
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
                raise CommissionError(f"MD03 {name}: the pump's flow was seen at only {len(turning)} steps up to "
                                      f"register {points[-1][0] if points else 0}: raise byte_max or check the motor")
            a, b = fit_line([p[0] for p in turning], [p[1] for p in turning])
            signs[name] = 1.0 if sum(w for _, w, _ in points if abs(w) >= s.flow_min) > 0 else -1.0
            fits[name] = {"offset": -a / b, "gain": 1.0 / b, "points": len(turning),
                          "still_below": max((abs(w) for bb, w, _ in points if bb < -a / b), default=0.0)}
            self.log(f"commission: MD03 {name}: dead band {-a / b:.2f}, gain {1 / b:.4f} counts per rad/s "
                     f"({len(turning)} steps)")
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
                                           "direction": md03_dir})]
        # the encoder: positive flow into chamber 1 raises the angle
        echecks = [("the actuator moved under the forward staircase", moved_fwd is not None,
                    "yes" if moved_fwd else f"not up to register {s.byte_max}")]
        values = {}
        if moved_fwd is not None and enc_dir is not None:
            byte, dc, w = moved_fwd
            zero = s.reference_angle - enc_dir * self.rest_counts / cpr
            self.found["encoder"] = {"direction": enc_dir, "zero_offset": round(zero, 6)}
            self.found["_move_omega"] = (byte + 10 - off) / gain       # a pump speed that moves the actuator
            values = {"moved_at_byte": byte, "count_change": dc, "direction": enc_dir, "zero_offset": zero,
                      "rest_counts": self.rest_counts}
        out.append(self._step("encoder", echecks, values))
        return out

    # --- 5. safety chain -------------------------------------------------------------------------------
    TRIALS = {"e-stop": "e-stop", "command timeout": "command watchdog", "angle limit": "angle limit"}

    def safety(self) -> Step:
        """Each stop triggered while the pump runs, with the calibration found; a trial whose fault is
        another one (a stall of this PC tripping the command watchdog first) is run again, twice at most."""
        from .bridge_io import BridgeIO
        b = self.cfg.bridge
        cal = BridgeParams(md03=dataclasses.replace(b.md03, **self.found["md03"]),
                           encoder=dataclasses.replace(b.encoder, **self.found["encoder"]),
                           transmitter=dataclasses.replace(b.transmitter, **self.found["transmitter"]),
                           safety=dataclasses.replace(b.safety, rearm_ramp=0.0))
        io = BridgeIO(cal, self.codec, self.bus, self.dt)
        checks, values = [], {}
        for trial, want in self.TRIALS.items():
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

    def _trial(self, io, cal, trial: str, want: str):
        s = self.s
        io.reset(activate=False)
        self.run(0.3)                                        # at rest: the raw core answers with stops
        io.apply(cal)
        last, t1 = None, time.monotonic()
        while time.monotonic() - t1 < 0.3 or last is None:  # its core sees the board again (heartbeat, frames)
            m = io.read(time.monotonic() + 0.1)
            if m is not None:
                last = m
                io.write(0.0, m)                             # inactive: a stop
            if time.monotonic() - t1 > 5.0:
                return False, "no samples through the bridge's core", {"fault": "no samples"}
        speed = s.safety_byte_above / cal.md03.gain          # this many register counts above the dead band
        extra = {}
        if trial == "angle limit":
            limit = last.angle + s.angle_margin
            io.apply(dataclasses.replace(cal, safety=dataclasses.replace(cal.safety, angle_max=limit)))
            extra = {"angle_max": limit}
            speed = self.found["_move_omega"]
        try:
            io.activate()
        except RuntimeError as e:
            return False, str(e), {"fault": str(e)}
        t0 = time.monotonic()
        trig, xs = None, []
        stops0 = io.stop_frames
        bound = (cal.safety.command_timeout if trial == "command timeout" else 0.0) + s.stop_within
        while time.monotonic() - t0 < 6.0:
            m = io.read(time.monotonic() + 0.1)
            if m is None:
                continue
            now = time.monotonic()
            xs.append((now, m.p1, m.p2))
            if trig is None and io.core.state == "fault":
                trig = now                                   # tripped (the angle limit's trigger, or too early)
            if trial == "e-stop" and trig is None and now - t0 > 0.5:
                trig = now
                io.estop()
            if trial == "command timeout" and now - t0 > 0.5:
                trig = trig or now                           # from here on no commands
                continue
            io.write(speed, m)
            if trig is not None and now - trig > bound + 0.3:
                break
        fault = io.core.fault
        io.deactivate()
        phi = s.reference_angle
        before = [x for x in xs if trig is not None and trig - 0.25 <= x[0] < trig]
        after = [x for x in xs if trig is not None and trig + bound <= x[0] < trig + bound + 0.25]
        w_before = self.pump_speed([x[0] for x in before], [x[1] for x in before], [x[2] for x in before], phi)[0]
        w_after = self.pump_speed([x[0] for x in after], [x[1] for x in after], [x[2] for x in after], phi)[0]
        stopped = math.isfinite(w_after) and abs(w_after) <= max(s.flow_min, 0.2 * abs(w_before))
        ok = want in fault and stopped and io.stop_frames > stops0
        detail = (f"fault '{fault or 'none'}', pump {w_before:.0f} -> {w_after:.1f} rad/s {1e3 * bound:.0f} ms "
                  f"after the trigger")
        return ok, detail, {"fault": fault, "pump_before": w_before, "pump_after": w_after, "bound": bound, **extra}

    # --- the whole procedure ------------------------------------------------------------------------------
    def _step(self, name, checks, values) -> Step:
        st = Step(name, all(ok for _, ok, _ in checks), values, checks)
        self.steps.append(st)
        self.log(st.line())
        return st

    def all(self) -> bool:
        try:
            self.link()
            self.transmitters()
            self.md03_and_encoder()
            if "encoder" in self.found:
                self.safety()
        finally:
            self.stop_motor(0.2)
        return all(st.passed for st in self.steps)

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
            return
        if yes:
            print(f"commission: {text} (--yes: assumed done)", flush=True)
            return
        input(f"commission: {text}, then press Enter ")
    return ask


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="commission", description=__doc__.split("\n\n")[0])
    ap.add_argument("bench", help="the bench's parameters file (ehs_bridge and ehs_commission sections)")
    ap.add_argument("--out", default="calibration.yaml", help="the calibration file to write")
    ap.add_argument("--report", default="", help="also write the steps and their values as JSON")
    ap.add_argument("--yes", action="store_true", help="the operator's actions (venting) are done already")
    a = ap.parse_args(argv)
    import yaml

    from ehs_core.files import find_config
    from ehs_core.schema import model_choice
    from ehs_runtime.scenario import load_yaml, node_parameters

    from .bridge_config import bridge_config
    from .protocol import Codec, open_bus
    try:
        path = find_config(a.bench)
        doc = load_yaml(path)
        sec = node_parameters(doc, "ehs_bridge", str(path))
        cfg = bridge_config(sec)
        choice = model_choice(sec)
        if choice.type != "eha":
            raise ConfigError("model.type", f"commissioning is for the pump bench (eha); got '{choice.type}'")
        own = (doc.get(COMMISSION_NODE) or {}).get("ros__parameters") or None    # not '/**': run, model are not its
        settings = from_mapping(CommissionParams, own, COMMISSION_NODE)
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
                                       p_offsets=(e.rig_p1_offset, e.rig_p2_offset))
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
                                              "calibration": cal}, indent=1, default=float))
    print(f"commission: {'PASS' if ok else 'FAIL'} ({sum(st.passed for st in c.steps)} of {len(c.steps)} steps)",
          flush=True)
    return code if code else (0 if ok else 1)


if __name__ == "__main__":
    raise SystemExit(main())
