"""The bridge as the composed real-time loop's I/O (ROS-free): read a sample, write a command.

ros2_control splits a hardware component into ``read()`` and ``write()`` that the controller
manager calls once per cycle; this is that split for the pump bench, on top of
:class:`~ehs_hw_bridge.core.BridgeCore` (frames <-> SI units, watchdogs, limits, latched faults)
and a python-can bus.

The clock is the board's: it samples the encoder and the two transmitters every ``dt`` and
sends EncoderCounts then Pressures.  So :meth:`BridgeIO.read` blocks until a complete sample has
arrived (or a deadline passes) instead of sleeping to the PC's own deadline: the command goes
out tens of microseconds after the sample instead of up to a period later, and the two clocks
cannot beat against each other.  ``ehs_bringup.rt_loop`` measures lateness against the
previous sample's arrival + dt (the sample stream's jitter as the PC sees it).

Every exit goes through :meth:`close`: the stop frame three times, then the bus is shut down.
A CAN send or receive error trips the core (stop, latched fault); the loop goes on reading so
that the fault reaches /diagnostics.
"""
from __future__ import annotations

import dataclasses
import time

from .core import ACTIVE, FAULT, BridgeCore, BridgeParams
from .protocol import Codec


class BridgeIO:
    clocked = False          # samples arrive on the board's clock (the sim I/O is clocked by the PC)

    def __init__(self, bridge: BridgeParams, codec: Codec, bus, dt: float):
        import can
        self._Message = can.Message
        self.core = BridgeCore(bridge, codec)
        self.codec = codec
        self.bus = bus
        self.dt = dt
        self.arrival = None        # monotonic time [s] the last complete sample arrived
        self.frames_sent = 0
        self.stop_frames = 0
        self.errors = 0
        self.closed = False

    # --- lifecycle ---------------------------------------------------------------------------
    def activate(self) -> None:
        self.core.activate(time.monotonic())

    def estop(self, reason: str = "e-stop service") -> None:
        """Stop now and latch the fault (until :meth:`reset`)."""
        self._send(self.core.trip(reason, time.monotonic()))

    def reset(self) -> str:
        """Clear a latched fault and enable the output again; returns the fault that was cleared."""
        was = self.core.reset()
        self.core.activate(time.monotonic())
        return was

    def close(self) -> None:
        """Safe state: stop, said three times (a lost frame must not leave the motor running)."""
        if self.closed:
            return
        if self.core.state == ACTIVE:
            self.core.deactivate()
        for _ in range(3):
            self._send(self.core.stop_frame())
        self.closed = True
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001 - the bus may already be gone
            pass

    # --- bus -----------------------------------------------------------------------------------
    def _send(self, frame) -> None:
        arb_id, data = frame
        try:
            self.bus.send(self._Message(arbitration_id=arb_id, data=data, is_extended_id=False))
            self.frames_sent += 1
            if self.core.is_stop(frame):
                self.stop_frames += 1
        except Exception as e:  # noqa: BLE001 - python-can raises per-interface errors
            self.errors += 1
            if self.core.state != FAULT:
                self.core.trip(f"CAN send failed: {e}", time.monotonic())

    def read(self, deadline: float):
        """Frames until a complete sample, or until ``deadline`` (monotonic s): the Measurement
        (``t`` = k dt, the board's sample clock) or None.  Watchdog and heartbeat frames go out
        while waiting."""
        core, bus = self.core, self.bus
        while True:
            now = time.monotonic()
            for f in core.tick(now):
                self._send(f)
            rem = deadline - now
            if rem <= 0.0:
                return None
            try:
                msg = bus.recv(timeout=min(rem, 0.002))
            except Exception as e:  # noqa: BLE001
                self.errors += 1
                if core.state != FAULT:
                    self._send(core.trip(f"CAN receive failed: {e}", time.monotonic()))
                time.sleep(min(max(rem, 0.0), 0.001))
                continue
            if msg is None:
                continue
            t = time.monotonic()
            m, frames = core.on_frame(msg.arbitration_id, bytes(msg.data), t)
            for f in frames:
                self._send(f)
            if m is not None:
                self.arrival = t
                return dataclasses.replace(m, t=m.k * self.dt)

    def flush(self) -> int:
        """Drop what the receive queue holds from before the loop started (a board streams
        all the time; its old samples are not the loop's to answer).  The frames still go
        through the core, so its sample counter stays continuous.  Returns frames dropped."""
        n = 0
        while True:
            try:
                msg = self.bus.recv(timeout=0.0)
            except Exception:  # noqa: BLE001 - read() reports bus errors
                return n
            if msg is None:
                return n
            self.core.on_frame(msg.arbitration_id, bytes(msg.data), time.monotonic())
            n += 1

    def write(self, u: float, m) -> bool:
        """Pump speed [rad/s] -> MotorCommand (stop unless active).  Returns saturated."""
        frame, sat = self.core.command(u, time.monotonic())
        self._send(frame)
        return sat

    def status(self) -> dict:
        c = self.core
        return {"state": c.state, "fault": c.fault, "sample": max(c.k, 0), "frames_in": c.frames_in,
                "frames_sent": self.frames_sent, "stop_frames_sent": self.stop_frames, "bus_errors": self.errors,
                **{f"bad_{k}": v for k, v in c.bad.items()}}


def start_emulator(plant_cfg, codec: Codec, md03, transmitter, channel: str, n_samples: int, dt: float):
    """The bench emulator on python-can's virtual bus in a thread of this process, in real time
    (1 kHz on the wall clock, the board's heartbeat watchdog on).  Returns (thread, stop event)."""
    import threading

    import can

    from .emulator import EmulatorCore, run_bus
    core = EmulatorCore(plant_cfg, codec, md03, transmitter)
    ebus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    stop = threading.Event()

    def body():
        try:
            run_bus(core, ebus, n_samples, dt, False, stop)
        finally:
            ebus.shutdown()
    th = threading.Thread(target=body, name="bench-emulator", daemon=True)
    th.start()
    return th, stop, core
