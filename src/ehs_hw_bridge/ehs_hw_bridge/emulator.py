"""Bench emulator: answers on the bench's CAN protocol with the EHA plant model behind it.

    ros2 run ehs_hw_bridge bench_emulator SCENARIO.yaml [--interface socketcan --channel vcan0] [--realtime]
        [--seconds S]

ROS-free.  It plays the I/O board: every sample it sends EncoderCounts and Pressures
(4-20 mA currents of the transmitters, with the scenario's pressure noise), every
100 ms BoardStatus and HeartbeatBoard; it applies each MotorCommand through the MD03
mapping (speed register -> pump speed).  The plant is ehs_core's PlantSimulator with
the scenario's ``ehs_plant`` section (true parameters, load, valves, sensors: the
encoder counts are the floor of the true angle, i.e. 5000 ppr x4 quantization).

* lockstep (default): sample k+1 is sent once the MotorCommand with Sequence = k mod 256
  has arrived (resent after 0.5 s), so a run is deterministic;
* ``--realtime``: 1 kHz on the wall clock, the last command held, and the board's own
  safety: no HeartbeatPC for 200 ms stops the motor.

In one process it runs on python-can's ``virtual`` interface (the bridge node starts the
emulator as a thread with ``emulator.enabled: true``); between processes, on vcan on a Linux
PC, or on ``--interface loopcan`` (ehs_hw_bridge.loopcan: UDP on 127.0.0.1, any machine).
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
import time

from ehs_core.files import find_config
from ehs_core.params import ConfigError
from ehs_core.schema import PlantConfig
from ehs_runtime.plant import PlantSimulator
from ehs_runtime.rt import Sleeper
from ehs_runtime.scenario import load_scenario

from .calibration import MD03Params, TransmitterParams, current_from_pressure, md03_speed
from .protocol import CanParams, Codec, FrameError


class EmulatorCore:
    """The board and the plant, without a bus or a clock."""

    def __init__(self, plant: PlantConfig, codec: Codec, md03: MD03Params = MD03Params(),
                 transmitter: TransmitterParams = TransmitterParams(), encoder=None,
                 p_offsets: tuple = (0.0, 0.0)):
        """``md03``, ``transmitter``: the rig's true MD03 mapping and transmitter range; ``encoder``
        (an EncoderParams, optional): the board's counter - its true direction and the angle where it
        reads 0 (default: the plant's own encoder counts); ``p_offsets``: what each transmitter reads
        above the true pressure.  Commissioning (ehs_hw_bridge.commission) finds them."""
        self.sim = PlantSimulator(plant)
        self.codec = codec
        self.md03 = md03
        self.tx = transmitter
        self.encoder = encoder
        self.p_offsets = p_offsets
        self.u = 0.0
        self.seq = None
        self.commands = 0
        self.bad = 0
        self.t_hb = None
        self.status_counter = 0

    def sample_frames(self) -> list:
        m = self.sim.measure()
        k = self.sim.k
        counts = int(m.encoder_counts)
        if self.encoder is not None:           # the board's counter: floor(d (angle - zero) cpr), as ehs_core.sensors
            e = self.encoder
            angle = self.sim.model.outputs(self.sim.x)[0]
            counts = math.floor(e.direction * (angle - e.zero_offset) * e.counts_per_rad)
        p1, p2 = m.p1 + self.p_offsets[0], m.p2 + self.p_offsets[1]
        return [self.codec.encode("EncoderCounts", {"Counts": counts, "Sample": k & 0xFFFF}),
                self.codec.encode("Pressures", {"P1Current": current_from_pressure(p1, self.tx),
                                                "P2Current": current_from_pressure(p2, self.tx),
                                                "P1": min(max(p1, 0.0), 6.5e7), "P2": min(max(p2, 0.0), 6.5e7)})]

    def vent(self) -> None:
        """The operator opens the bypass: both chambers go to the tank pressure (commissioning's
        transmitter step, emulated).  The pump's own circuit (ehs_core.models.eha): state
        (phi, phi_dot, P1, P2, omega_m)."""
        x = list(self.sim.x)
        x[2] = x[3] = self.sim.model.params.P_tank
        self.sim.x = tuple(x)
        self.sim._measured = None

    def status_frames(self) -> list:
        self.status_counter = (self.status_counter + 1) & 0xFF
        return [self.codec.encode("BoardStatus", {"CurrentLimit": 0, "OverTemperature": 0, "Busy": 0,
                                                  "Temperature": 35, "MotorCurrent": min(25.5, abs(self.u) * 0.02),
                                                  "Counter": self.status_counter,
                                                  "CommandSequence": self.seq or 0}),
                self.codec.encode("HeartbeatBoard", {"Counter": self.status_counter, "State": 1})]

    def on_frame(self, arb_id: int, data: bytes, t: float | None = None) -> None:
        try:
            name, v = self.codec.decode(arb_id, data)
        except FrameError:
            self.bad += 1
            return
        if name == "MotorCommand":
            try:
                self.u = md03_speed(int(v["Direction"]), int(v["Speed"]), self.md03)
            except ValueError:
                self.u = 0.0                  # an invalid MD03 command register stops the motor
                self.bad += 1
            self.seq = int(v["Sequence"])
            self.commands += 1
        elif name == "HeartbeatPC":
            self.t_hb = t

    def advance(self) -> None:
        self.sim.advance(self.u)


def run_bus(core: EmulatorCore, bus, n_samples: int, dt: float, lockstep: bool, stop: threading.Event,
            resend: float = 0.5) -> int:
    """Drive ``core`` on ``bus`` until n_samples are done or ``stop`` is set; returns samples done."""
    import can

    def send(frames):
        for arb_id, data in frames:
            bus.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))

    sleeper = Sleeper()          # real time: absolute CLOCK_MONOTONIC deadlines, 1 ns timer slack
    send(core.sample_frames() + core.status_frames())
    t_sent = time.monotonic()
    next_status = t_sent + 0.1
    anchor = t_sent
    while not stop.is_set() and core.sim.k < n_samples:
        now = time.monotonic()
        if lockstep:
            msg = bus.recv(timeout=0.05)
            if msg is not None:
                core.on_frame(msg.arbitration_id, bytes(msg.data), now)
            if core.seq is not None and core.seq == (core.sim.k & 0xFF) and core.commands:
                core.advance()
                core.seq = None
                send(core.sample_frames())
                t_sent = time.monotonic()
            elif now - t_sent > resend:
                send(core.sample_frames())       # unanswered: resend the sample
                t_sent = now
        else:
            # as the board's timer interrupt: sleep to the absolute deadline, then take what the
            # CAN receive queue holds (the last MotorCommand is the one applied over the next sample)
            sleeper.until(int((anchor + (core.sim.k + 1) * dt) * 1e9))
            while True:
                msg = bus.recv(timeout=0.0)
                if msg is None:
                    break
                core.on_frame(msg.arbitration_id, bytes(msg.data), time.monotonic())
            if core.t_hb is not None and time.monotonic() - core.t_hb > 0.2:
                core.u = 0.0                     # the board's own heartbeat watchdog
            core.advance()
            send(core.sample_frames())
        if now >= next_status:
            send(core.status_frames())
            next_status = now + 0.1
    return core.sim.k


def start_emulator(plant_cfg, codec: Codec, md03: MD03Params, transmitter: TransmitterParams, channel: str,
                   n_samples: int, dt: float, lockstep: bool, stop: threading.Event, ready=None, on_done=None,
                   encoder=None, p_offsets: tuple = (0.0, 0.0)):
    """The bench emulator on python-can's virtual bus ``channel`` in a thread of this process (the
    in-process hardware path of a simulated experiment).  ``ready()`` (optional) is polled until
    true before sample 0, then the graph gets 0.5 s to settle, as the sim plant's settle time;
    ``on_done(k)`` (optional) is called when the run is over.  Returns (thread, EmulatorCore)."""
    import can
    core = EmulatorCore(plant_cfg, codec, md03, transmitter, encoder, p_offsets)
    ebus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)

    def body():
        try:
            if ready is not None:
                while not stop.is_set() and not ready():
                    time.sleep(0.01)
                time.sleep(0.5)
            k = run_bus(core, ebus, n_samples, dt, lockstep, stop)
        finally:
            ebus.shutdown()
        if on_done is not None:
            on_done(k)
    th = threading.Thread(target=body, name="bench-emulator", daemon=True)
    th.start()
    return th, core


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_emulator", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario YAML: its ehs_plant section is the emulated rig")
    ap.add_argument("--interface", default="socketcan")
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--realtime", action="store_true", help="1 kHz on the wall clock instead of lockstep")
    ap.add_argument("--seconds", type=float, default=0.0,
                    help="samples to emulate, in seconds (default: the scenario's run.duration)")
    a = ap.parse_args(argv)
    try:
        scn = load_scenario(str(find_config(a.scenario)))
        codec = Codec(CanParams(interface=a.interface, channel=a.channel))
    except ConfigError as e:
        print(f"bench_emulator: {e}", file=sys.stderr)
        return 2
    import can
    try:
        bus = can.Bus(interface=a.interface, channel=a.channel)
    except Exception as e:  # noqa: BLE001 - python-can raises per-interface errors
        print(f"bench_emulator: cannot open CAN {a.interface}:{a.channel}: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    import signal
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        n = int(round(a.seconds / scn.plant.run.dt)) if a.seconds > 0 else scn.plant.run.n_samples
        print(f"bench_emulator: {n} samples on {a.interface}:{a.channel}"
              f" ({'real time' if a.realtime else 'lockstep'})", file=sys.stderr, flush=True)
        k = run_bus(EmulatorCore(scn.plant, codec), bus, n, scn.plant.run.dt, not a.realtime, stop)
    finally:
        bus.shutdown()
    print(f"bench_emulator: {k} samples", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

