"""The whole bench in software, firmware included: the board's real firmware logic (ehs_fw/logic.py)
on CPython, its hardware layer simulated by the project's EHA plant, on a python-can bus.

    ./ehs sh python firmware/sim_board.py SCENARIO.yaml --interface loopcan --channel bench1 \\
        [--realtime] [--seconds S]

Beside it, bridge_node (``can.interface: loopcan``, the same channel) and controller_node close the
loop through it: three processes, as on the rig (tests/firmware/test_software_bench.py).  What the
simulated hardware does, per sample:

* the encoder counter is the plant's encoder count (5000 ppr x4, the floor of the true angle);
* the two ADC channels are the transmitters' 4-20 mA currents (the scenario's pressure noise, the
  emulator's transmitter calibration) over the firmware's shunt, quantised to 12 bits;
* the MD03 holds its registers as the firmware writes them over I2C; its command and speed registers
  drive the pump through the MD03 mapping (ehs_hw_bridge.calibration.md03_speed), and its status
  register can be set (``--fault-at SAMPLE:over-current``) to exercise the board's fault path.

Lockstep (default): the next sample waits until the firmware has applied the MotorCommand that
answers this one (its Sequence = k mod 256), and the firmware's clock is the run's (sample k at
k ms), so its watchdogs judge the PC by the run's pace and a run is deterministic: the same
commands at the same samples, however this VM schedules the three processes (the bridge sends a
HeartbeatPC with every 100th answer in lockstep).  A wait for an answer longer than
``LOCKSTEP_SLACK`` of wall time moves the clock on by the excess, so a PC that dies mid-run still
has the motor stopped by the board's own watchdogs.  ``--realtime``: 1 kHz to absolute deadlines on
the wall clock, the frames received by the tick applied over the next sample (as the board's timer
interrupt).
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "ehs_fw"))

import logic  # noqa: E402  (the firmware)

LOCKSTEP_SLACK = 1.0      # [s] of waiting for one answer before the lockstep clock follows the wall clock


class SimHal:
    """The board's hardware layer backed by the EHA plant (see the module docstring)."""

    def __init__(self, plant_cfg, md03, transmitter, cfg: "logic.Config", send):
        from ehs_runtime.plant import PlantSimulator
        self.sim = PlantSimulator(plant_cfg)
        self.md03p, self.tx, self.cfg = md03, transmitter, cfg
        self.regs = bytearray(8)
        self.send = send
        self.i2c_writes = 0

    def encoder_count(self):
        return int(self.sim.measure().encoder_counts)

    def _raw(self, pa):
        from ehs_hw_bridge.calibration import current_from_pressure
        ma = current_from_pressure(pa, self.tx)
        volts = ma * 1e-3 * self.cfg.shunt_mohm * 1e-3
        return min(max(int(round(volts * 1e6 / self.cfg.adc_vref_uv * self.cfg.adc_full_scale)), 0),
                   self.cfg.adc_full_scale)

    def adc_read(self):
        m = self.sim.measure()
        return self._raw(m.p1), self._raw(m.p2)

    def md03_write(self, register, values):
        self.i2c_writes += 1
        for i, v in enumerate(values):
            if register + i != logic.REG_STATUS:          # read-only
                self.regs[register + i] = v

    def md03_read(self, register, n):
        u = abs(self.speed())
        self.regs[logic.REG_TEMPERATURE] = 35
        self.regs[logic.REG_CURRENT] = min(255, int(u * 0.2))
        return bytes(self.regs[register:register + n])

    def can_send(self, can_id, data):
        self.send(can_id, data)

    def speed(self) -> float:
        from ehs_hw_bridge.calibration import md03_speed
        try:
            return md03_speed(self.regs[logic.REG_COMMAND], self.regs[logic.REG_SPEED], self.md03p)
        except ValueError:
            return 0.0

    def advance(self):
        self.sim.advance(self.speed())


def run(scenario: str, interface: str, channel: str, realtime: bool, seconds: float, fault_at: str = "",
        stop: threading.Event | None = None) -> dict:
    import can

    from ehs_core.files import find_config
    from ehs_hw_bridge.calibration import MD03Params, TransmitterParams
    from ehs_runtime.scenario import load_scenario
    scn = load_scenario(str(find_config(scenario)))
    plant = scn.plant
    dt = plant.run.dt
    n = int(round(seconds / dt)) if seconds > 0 else plant.run.n_samples
    fault_k, fault_bits = -1, 0
    if fault_at:
        k, what = fault_at.split(":")
        fault_k, fault_bits = int(k), {"over-current": logic.ST_OVER_CURRENT,
                                       "over-temperature": logic.ST_OVER_TEMPERATURE}[what]
    stop = stop or threading.Event()
    bus = can.Bus(interface=interface, channel=channel, receive_own_messages=False)

    def send(can_id, data):
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    cfg = logic.Config()
    hal = SimHal(plant, MD03Params(), TransmitterParams(), cfg, send)
    board = _LoggingBoard(hal, cfg)
    t0 = time.monotonic()
    dt_us = int(round(dt * 1e6))
    clock = {"k": 0, "late_us": 0, "since": t0}      # lockstep: sample k at k dt (+ the waits past the slack)

    def now_us():
        if realtime:
            return int((time.monotonic() - t0) * 1e6)
        over = time.monotonic() - clock["since"] - LOCKSTEP_SLACK
        if over > 0.0:                                  # no answer for a long while: the wall clock takes over
            clock["late_us"] += int(over * 1e6)
            clock["since"] += over
        return clock["k"] * dt_us + clock["late_us"]

    def take(timeout):
        msg = bus.recv(timeout=timeout)
        while msg is not None:
            board.on_frame(msg.arbitration_id, bytes(msg.data), now_us())
            msg = bus.recv(timeout=0.0)

    from ehs_runtime.rt import Sleeper
    from ehs_runtime.timing import StreamingQuantiles
    sleeper = Sleeper()
    tick_costs = StreamingQuantiles()        # fixed memory, however long the run
    try:
        board.tick(now_us())                               # sample 0
        k, seen = 0, board.commands
        t_sent = time.monotonic()
        while k < n and not stop.is_set():
            if realtime:
                sleeper.until(int((t0 + (k + 1) * dt) * 1e9))
                take(0.0)
            else:
                take(0.05)
                # lockstep: sample k is answered by a MotorCommand whose Sequence is k mod 256
                if not (board.commands > seen and board.received == (k & 0xFF)):
                    if time.monotonic() - t_sent > 0.5:
                        board.sample -= 1                  # resend the unanswered sample, same number
                        board.tick(now_us())
                        t_sent = time.monotonic()
                    continue
            if k == fault_k:
                hal.regs[logic.REG_STATUS] = fault_bits
            hal.advance()
            k += 1
            clock["k"], clock["since"] = k, time.monotonic()
            seen = board.commands
            c0 = time.perf_counter()
            board.tick(now_us())
            tick_costs.add(time.perf_counter() - c0)
            t_sent = time.monotonic()
    finally:
        bus.shutdown()
    return {"samples": k, "stops": board.stops, "stop_reason": board.stop_reason, "fault": board.fault,
            "bad_frames": board.bad_frames, "i2c_writes": hal.i2c_writes,
            "tick_p50_us": 1e6 * tick_costs.percentile(50) if len(tick_costs) else None}


class _LoggingBoard(logic.Board):
    """The firmware's Board, printing each stop it makes on its own (a reason given) with the sample
    and the wall-clock time, so that a test or an operator sees when the board stopped the motor."""

    def stop(self, reason):
        was = self.running
        super().stop(reason)
        if was:
            print(f"sim_board: motor stopped at sample {self.sample} (t {time.time():.6f}): "
                  f"{reason or 'a stop command from the PC'}", flush=True)

    def _motor_command(self, cmd, now_us):
        was = self.running
        super()._motor_command(cmd, now_us)
        if self.running and not was:
            print(f"sim_board: motor driven from sample {self.sample}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sim_board", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario YAML: its ehs_plant section is the simulated rig")
    ap.add_argument("--interface", default="loopcan")
    ap.add_argument("--channel", default=os.environ.get("EHS_BENCH_CHANNEL", "bench"))
    ap.add_argument("--realtime", action="store_true")
    ap.add_argument("--seconds", type=float, default=0.0)
    ap.add_argument("--fault-at", default="", metavar="SAMPLE:over-current|over-temperature")
    a = ap.parse_args(argv)
    res = run(a.scenario, a.interface, a.channel, a.realtime, a.seconds, a.fault_at)
    print(f"sim_board: {res}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
