"""Bench emulator: the I/O board's firmware on the bench's CAN protocol with the EHA plant behind it.

    ros2 run ehs_hw_bridge bench_emulator SCENARIO.yaml [--interface socketcan --channel vcan0] [--realtime]
        [--seconds S] [--fault-at SAMPLE:FAULT ...]

ROS-free.  The board is the one board model (:mod:`ehs_hw_bridge.board_model`): the firmware's own
logic (firmware/ehs_fw) with the MD03, the encoder (and its index), the transmitters and the motor power
relay modelled around it; the rig behind them is ehs_core's PlantSimulator with the scenario's
``ehs_plant`` section (true parameters, load, valves, sensors).  It sends EncoderCounts and Pressures
every sample, HeartbeatBoard and BoardStatus at boot and every 100 ms, applies each MotorCommand to the
MD03's registers, and stops the motor on its own as the firmware does.

* lockstep (default): sample k+1 is sent once the MotorCommand with Sequence = k mod 256 has been
  applied (resent after 0.5 s), so a run is deterministic;
* ``--realtime``: 1 kHz on the wall clock, the last command held.

In one process it runs on python-can's ``virtual`` interface (the bridge node starts the emulator as
a thread with ``emulator.enabled: true``); between processes, on vcan on a Linux PC, or on
``--interface loopcan`` (ehs_hw_bridge.loopcan: UDP on 127.0.0.1, any machine).
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

from ehs_core.files import find_config
from ehs_core.params import ConfigError
from ehs_core.schema import PlantConfig
from ehs_runtime.scenario import load_scenario

from .board_model import FAULTS, BoardHardware, EmulatedBoard, PlantRig, bus_sender, run_board
from .calibration import MD03Params, TransmitterParams
from .protocol import CanParams, Codec


def emulated_board(plant: PlantConfig, send, md03: MD03Params = MD03Params(),
                   transmitter: TransmitterParams = TransmitterParams(), encoder=None, p_offsets: tuple = (0.0, 0.0),
                   index_angle: float = 0.3, log=None, seed: int | None = 0, cfg=None) -> EmulatedBoard:
    """The board of the emulated rig: ``md03``, ``transmitter`` its true MD03 mapping and transmitter
    range; ``encoder`` (an EncoderParams, optional): its counter's true direction and the angle at which it
    reads 0 (where the board was powered up; default: angle 0, the default calibration's zero);
    ``p_offsets`` what each transmitter reads above the true pressure; ``index_angle`` the true angle of
    the encoder's index pulse.  Commissioning (ehs_hw_bridge.commission) finds them.  ``cfg``: the board's
    firmware Config (default: the firmware's own)."""
    from ehs_core.sensors import EncoderParams
    e = encoder or EncoderParams()
    rig = PlantRig(plant)
    hw = BoardHardware(rig, send, md03, transmitter, counts_per_rad=e.counts_per_rad, encoder_direction=e.direction,
                       index_angle=index_angle, p_offsets=p_offsets, zero_angle=e.zero_offset, cfg=cfg)
    return EmulatedBoard(hw, log=log, seed=seed)


def start_emulator(plant_cfg, codec: Codec, md03: MD03Params, transmitter: TransmitterParams, channel: str,
                   n_samples: int, dt: float, lockstep: bool, stop: threading.Event, ready=None, on_done=None,
                   encoder=None, p_offsets: tuple = (0.0, 0.0), index_angle: float = 0.3, faults: dict | None = None,
                   timed_faults: list | None = None, currents=None, cfg=None):
    """The bench emulator on python-can's virtual bus ``channel`` in a thread of this process (the
    in-process hardware path of a simulated experiment).  ``ready()`` (optional) is polled until true
    before sample 0, then the graph gets 0.5 s to settle, as the sim plant's settle time; ``on_done(k)``
    (optional) is called when the run is over.  Returns (thread, EmulatedBoard)."""
    import can
    ebus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    board = emulated_board(plant_cfg, bus_sender(ebus), md03, transmitter, encoder, p_offsets, index_angle, cfg=cfg)
    if currents is not None:
        board.hw.tx_override = list(currents)

    def settled():
        if ready is None:
            return True
        if not ready():
            return False
        time.sleep(0.5)
        return True

    def body():
        try:
            k = run_board(board, ebus, n_samples, dt, lockstep, stop, faults=faults, ready=settled,
                          timed_faults=list(timed_faults or ()))
        finally:
            ebus.shutdown()
        if on_done is not None:
            on_done(k)
    th = threading.Thread(target=body, name="bench-emulator", daemon=True)
    th.start()
    return th, board


def parse_faults(items) -> dict:
    """--fault-at SAMPLE:FAULT items -> {sample: fault}."""
    out = {}
    for item in items or ():
        k, sep, what = item.partition(":")
        if not sep or not k.isdigit() or what not in FAULTS:
            raise ConfigError("--fault-at", f"'{item}': want SAMPLE:FAULT with FAULT one of {', '.join(FAULTS)}")
        out[int(k)] = what
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_emulator", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario YAML: its ehs_plant section is the emulated rig")
    ap.add_argument("--interface", default="socketcan")
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--realtime", action="store_true", help="1 kHz on the wall clock instead of lockstep")
    ap.add_argument("--seconds", type=float, default=0.0,
                    help="samples to emulate, in seconds (default: the scenario's run.duration)")
    ap.add_argument("--fault-at", action="append", default=[], metavar="SAMPLE:FAULT",
                    help=f"inject a board-side fault at a sample ({', '.join(FAULTS)}); repeatable")
    a = ap.parse_args(argv)
    try:
        scn = load_scenario(str(find_config(a.scenario)))
        Codec(CanParams(interface=a.interface, channel=a.channel))
        faults = parse_faults(a.fault_at)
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
        board = emulated_board(scn.plant, bus_sender(bus), log=lambda s: print(f"bench_emulator: {s}", file=sys.stderr,
                                                                            flush=True))
        k = run_board(board, bus, n, scn.plant.run.dt, not a.realtime, stop, faults=faults)
    finally:
        bus.shutdown()
    print(f"bench_emulator: {k} samples", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
