"""Time to a safe output, per fault, measured on this machine (figures for docs/safety.md).

    ./ehs bench-safety [--repeats N] [--json] [--report RESULT.json]

Each fault is injected N times into the real nodes, built in this process on a private ROS
context (no other graph is touched), and the time from the injection to the safe output is taken
where the actuator would see it:

* bridge (``BridgeNode`` with its reader thread and an executor, on a private virtual CAN bus): the
  firmware's own board (ehs_hw_bridge.board_model) on a rig held still samples at 1 kHz, a command
  thread sends pump-speed commands at 1 kHz through the node's command callback; the time runs
  from the sample the fault entered (or the last good frame, for a silence) to the first stop frame
  the board receives.  The board's own faults (the MD03's limiter held, an I2C error, the hardwired
  e-stop) are judged and latched by the firmware, which tells the bridge (HeartbeatBoard State 3).
  Between repeats the fault is removed and ``~/reset`` re-arms the output (and the board, through the
  PC's idle state).
* controller (``ControllerNode``): a bad sample -> the safe command (the same sample; the time is
  the node's processing), a stopped sensor stream -> an ERROR on /diagnostics, an ActuatorStatus
  fault -> the safe command at the next sample.
* real-time sim plant (``PlantNode.realtime_loop``): commands stop -> input 0.
* recorder (the ``ehs_record recorder`` executable): ``kill -9`` while 1 kHz of messages flow ->
  the time between the last message sent and the last one in the bag (the data a kill loses).
* processes (issue 18): the whole bench as three processes on a CAN bus between processes
  (``firmware/sim_board.py --realtime``: the board's firmware logic on the EHA plant; bridge_node;
  controller_node; loopcan): kill -9 and SIGSTOP of the controller, kill -9 and SIGTERM of the
  bridge, SIGSTOP of the board, the e-stop service; from the signal (or the e-stop request) to the
  board's motor stop as the firmware logs it (the bridge's trip, for a frozen board), on the wall
  clock both processes share.  At most 3 repeats: each starts the three processes.

These are wall-clock figures of a shared VM that stalls up to ~100 ms now and then: the maxima
include such stalls; the medians are the reflexes.  The configured bound of each (a timeout, or
"at once") is printed beside it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

from ehs_runtime.timing import percentile


# ------------------------------------------------------------------------------------ the bridge

def pace(t_next: float, period: float = 1e-3) -> float:
    """Sleep until the next tick of a ``period`` grid that started at ``t_next``; a grid more than
    50 ms behind (a stalled VM) restarts from now instead of bursting to catch up."""
    t_next += period
    delay = t_next - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    elif delay < -0.05:
        t_next = time.monotonic()
    return t_next

class TestBoard:
    """The I/O board's end of a virtual bus: the firmware's own board (ehs_hw_bridge.board_model, the
    project's one board model) on a rig held still, sampling at 1 kHz in real time in a thread.  Faults
    are injected at the start of a sample (``inject``); the first stop frame the board receives after an
    injection is recorded."""

    def __init__(self, channel: str, codec):
        import can

        from ehs_hw_bridge.board_model import BoardHardware, EmulatedBoard, StaticRig
        self.codec = codec
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.rig = StaticRig(angle=0.5)
        self.last_sent: dict = {}                  # frame id -> monotonic time it was last sent
        send = self._send

        self.hw = BoardHardware(self.rig, send, zero_angle=0.0)
        self.hw.tx_override = [8.0, 6.0]
        self.board = EmulatedBoard(self.hw)
        on_frame = self.board.on_frame

        def heard(can_id, data, now_us):           # every PC frame the board takes
            if self.armed_at is not None and self.stopped_at is None and can_id == codec.id_of["MotorCommand"] \
                    and data[1] == 0 and (data[0] & 3) == 0:
                self.stopped_at = time.monotonic()
            on_frame(can_id, data, now_us)
        self.board.on_frame = heard
        self.stop = threading.Event()
        self.armed_at = None          # monotonic time of the injection
        self.stopped_at = None        # first stop frame after it
        self.pending = None
        self.injected_at = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _send(self, can_id, data):
        import can
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        self.last_sent[can_id] = time.monotonic()

    def _run(self):
        from ehs_hw_bridge.board_model import run_board
        run_board(self.board, self.bus, 10 ** 9, 1e-3, False, self.stop, on_sample=self._sample)

    def _sample(self, _k):
        if self.pending:
            fn, self.pending = self.pending, None
            fn()
            self.injected_at = time.monotonic()

    def start(self):
        self.thread.start()

    def inject(self, fn) -> float:
        """Call ``fn()`` (it changes the board's hardware) at the start of the board's next sample; returns
        that instant (the faulty frames go out right after it)."""
        self.injected_at = None
        self.pending = fn
        if not _wait(lambda: self.injected_at is not None, 5.0):
            raise RuntimeError("the test board's stream stopped")
        return self.injected_at

    def heal(self):
        """Every injected fault removed (the board re-arms through the PC's idle state)."""
        hw = self.hw
        hw.tx_override, hw.drop_ids, hw.i2c_fail, hw.estop = [8.0, 6.0], set(), False, False
        hw.regs[1] = 0
        self.rig.angle_rad = 0.5

    def arm(self, t=None):
        self.stopped_at = None
        self.armed_at = time.monotonic() if t is None else t

    def close(self):
        self.stop.set()
        self.thread.join(timeout=2)
        self.bus.shutdown()


def _fault_label(fault: str) -> str:
    """A latched fault's cause, short: the board's own named as the board names it (BoardStatus.Fault)."""
    head = "board: fault latched on the board ("
    if fault.startswith(head):
        return "board: " + fault[len(head):].split(";")[0]
    if fault.startswith("board: "):
        return fault.split(";")[0].split(" (")[0]
    return fault.split(":")[0].split(" (")[0]


def _bench_doc():
    from ehs_core.files import find_config
    from ehs_core.yamlio import safe_load
    with open(find_config("scenarios/bench_ch6a_esmobc.yaml")) as f:
        return safe_load(f)


def _context(params_file: Path, *ros_args):
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(params_file), *ros_args])
    return ctx


def _wait(cond, timeout):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.0005)
    return False


def bridge_cases(repeats: int, tmp: Path) -> dict:
    """Every bridge fault, ``repeats`` times each: ms from the injection to the first stop frame."""
    import yaml
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from ehs_hw_bridge.bridge_node import BridgeNode
    from ehs_hw_bridge.core import ACTIVE, FAULT
    from ehs_hw_bridge.protocol import Codec
    from ehs_msgs.msg import ActuatorCommand
    doc = _bench_doc()
    channel = f"bench_safety_{uuid.uuid4().hex[:8]}"
    sec = doc["ehs_bridge"]["ros__parameters"]
    sec["can"] = {"interface": "virtual", "channel": channel}
    sec["autostart"] = False
    sec.setdefault("safety", {})["rearm_ramp"] = 0.0        # these are stop times, not start-up
    f = tmp / "bridge.yaml"
    f.write_text(yaml.safe_dump(doc, sort_keys=False))
    ctx = _context(f)
    node = BridgeNode(context=ctx)
    board = TestBoard(channel, Codec(node.cfg.can))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()
    spin = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.01) for _ in iter(stop.is_set, True)],
                            daemon=True)
    cmd = {"on": True, "mode": ActuatorCommand.MODE_PUMP_SPEED}

    def commands():
        from ehs_ros.wire import CommandWire
        t_next = time.monotonic()
        while not stop.is_set():
            if cmd["on"]:
                node.on_command(CommandWire.encode(0, 0.0, cmd["mode"], 100.0, False, False))   # raw, as subscribed
                cmd["last"] = time.monotonic()
            t_next = pace(t_next)
    commander = threading.Thread(target=commands, daemon=True)
    s = node.cfg.bridge.safety
    out = {}
    try:
        board.start()
        node.trigger_configure()
        assert _wait(lambda: node.io.core.t_enc is not None, 10.0), "the bridge receives no frames"
        node.trigger_activate()
        spin.start()
        commander.start()

        def rearm():
            board.heal()
            cmd["on"], cmd["mode"] = True, ActuatorCommand.MODE_PUMP_SPEED
            for _ in range(200):
                time.sleep(0.01)
                node.on_reset(Trigger.Request(), Trigger.Response())
                if node.io.core.state == ACTIVE and board.board.board.power:
                    time.sleep(0.05)
                    return
            raise RuntimeError(f"the bridge does not re-arm: {node.io.core.fault}; the board's fault "
                               f"{board.board.board.fault}")

        def measure(name, bound_ms, inject, timeout=5.0, detector="bridge"):
            times, faults = [], set()
            for _ in range(repeats):
                rearm()
                t0 = inject()
                board.arm(t0)
                if not _wait(lambda: board.stopped_at is not None, timeout):
                    raise RuntimeError(f"{name}: no stop frame within {timeout} s (state {node.io.core.state})")
                times.append(1e3 * (board.stopped_at - t0))
                faults.add(_fault_label(node.io.core.fault))
            out[name] = {"detector": detector, "bound_ms": bound_ms, "n": len(times),
                         "p50_ms": percentile(times, 50), "max_ms": max(times), "fault": sorted(faults)}

        hw = board.hw

        def setter(fn):
            return lambda: board.inject(fn)

        def silence(ids):
            def inject():
                board.inject(lambda: hw.drop_ids.update(ids))
                time.sleep(0.003)             # the last frame sent before the drop took effect
                return max(board.last_sent.get(i, 0.0) for i in ids)
            return inject
        codec = board.codec
        enc_id, press_id, hb_id = (codec.id_of[n] for n in ("EncoderCounts", "Pressures", "HeartbeatBoard"))
        measure("transmitter current 0 mA (broken wire)", 0.0, setter(lambda: hw.tx_override.__setitem__(0, 0.0)))
        measure("transmitter current 22 mA (short)", 0.0, setter(lambda: hw.tx_override.__setitem__(1, 22.0)))
        measure("Pressures frames stop, EncoderCounts go on", 1e3 * s.sensor_timeout, silence({press_id}))
        measure("the board falls silent (no frames)", 1e3 * s.sensor_timeout, silence({enc_id, press_id}))
        from ehs_fw import logic as fw
        cfgb = board.board.cfg
        # the board's own faults, judged by the firmware and latched there (HeartbeatBoard State 3)
        # the limiter flags are judged at the status reads (every status_every samples): first seen up to
        # one period after the onset, latched at the read that finds them held trip_us: + two periods
        period_ms = cfgb.status_every * 1e-3 * cfgb.sample_us
        measure("board: MD03 over-temperature held (the firmware latches)",
                1e-3 * cfgb.over_temperature_trip_us + 2 * period_ms,
                setter(lambda: hw.regs.__setitem__(1, fw.ST_OVER_TEMPERATURE)), detector="board -> bridge")
        measure("board: MD03 current limit held (the firmware latches)",
                1e-3 * cfgb.current_limit_trip_us + 2 * period_ms,
                setter(lambda: hw.regs.__setitem__(1, fw.ST_CURRENT_LIMIT)), detector="board -> bridge")
        # seen at the sample, State 3 sent with the next (the board's outbox): two samples
        two = 2e-3 * cfgb.sample_us
        measure("board: I2C error with the MD03 (State 3)", two, setter(lambda: setattr(hw, "i2c_fail", True)),
                detector="board -> bridge")
        measure("board: hardwired e-stop chain opens", two, setter(lambda: setattr(hw, "estop", True)),
                detector="board -> bridge")
        measure("board heartbeat stops", 1e3 * s.board_timeout, silence({hb_id}))

        def commands_stop():
            cmd["on"] = False
            time.sleep(0.003)
            return cmd["last"]
        measure("commands stop (command watchdog)", 1e3 * s.command_timeout, commands_stop)
        measure("a valve voltage sent to the pump bridge", 0.0,
                lambda: (time.monotonic(), cmd.__setitem__("mode", ActuatorCommand.MODE_VALVE_VOLTAGE))[0])
        measure("angle beyond the software limit", 0.0,
                setter(lambda: setattr(board.rig, "angle_rad", s.angle_max + 0.05)))
        measure("e-stop service", 0.0, lambda: (time.monotonic(), node.on_estop(Trigger.Request(),
                                                                                  Trigger.Response()))[0])
        # a second controller on the command topic: found by the 50-Hz supervision after discovery
        import rclpy

        from ehs_ros import topics
        times = []
        for i in range(repeats):
            rearm()
            other = rclpy.create_node(f"second_controller_{i}", context=ctx)
            first = rclpy.create_node(f"first_controller_{i}", context=ctx)
            p1 = first.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP)
            t0 = time.monotonic()
            board.arm(t0)
            p2 = other.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP)
            ok = _wait(lambda: board.stopped_at is not None, 10.0)
            first.destroy_publisher(p1)
            other.destroy_publisher(p2)
            first.destroy_node()
            other.destroy_node()
            if not ok:
                raise RuntimeError("second publisher: no stop")
            times.append(1e3 * (board.stopped_at - t0))
            _wait(lambda: len(node.get_publishers_info_by_topic(topics.COMMAND)) == 0, 10.0)
        out["a second node publishes commands"] = {"detector": "bridge", "bound_ms": 20.0, "n": len(times),
                                                  "p50_ms": percentile(times, 50), "max_ms": max(times),
                                                  "fault": ["publishers on ehs/command (graph discovery + 50-Hz check)"]}
        # the lifecycle and ehs/actuator_status follow the core (50-Hz supervision)
        from ehs_ros.rclpy_compat import lifecycle_state
        times = []
        for _ in range(repeats):
            rearm()
            _wait(lambda: lifecycle_state(node) == "active", 5.0)
            t0 = time.monotonic()
            node.on_estop(Trigger.Request(), Trigger.Response())
            if not _wait(lambda: lifecycle_state(node) == "inactive", 5.0):
                raise RuntimeError("the lifecycle stays active during a latch")
            times.append(1e3 * (time.monotonic() - t0))
        out["lifecycle leaves 'active', ehs/actuator_status FAULT"] = {
            "detector": "bridge", "bound_ms": 20.0, "n": len(times), "p50_ms": percentile(times, 50),
            "max_ms": max(times), "fault": ["supervision at 50 Hz"]}
        assert node.io.core.state == FAULT
    finally:
        stop.set()
        for th in (spin, commander):
            if th.is_alive():
                th.join(timeout=2)
        node.on_exit()
        board.close()
        ex.shutdown()
        node.destroy_node()
        import rclpy
        rclpy.shutdown(context=ctx)
    return out


# ---------------------------------------------------------------------------------- the controller
def controller_cases(repeats: int, tmp: Path) -> dict:
    import dataclasses

    import yaml
    from rclpy.executors import SingleThreadedExecutor

    from ehs_controllers.controller_node import ControllerNode
    from ehs_core.files import find_config
    from ehs_core.signals import Measurement
    from ehs_core.yamlio import safe_load
    from ehs_msgs.msg import ActuatorStatus
    from ehs_ros import convert
    from ehs_ros.wire import CommandWire
    from std_srvs.srv import Trigger
    with open(find_config("scenarios/ch6a_esmobc.yaml")) as fh:
        doc = safe_load(fh)
    doc["/**"]["ros__parameters"]["run"]["mode"] = "realtime"
    f = tmp / "ctrl.yaml"
    f.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = {}
    good = Measurement(k=0, t=0.0, angle=0.6, p1=4.0e6, p2=3.0e6)

    def fresh():
        ctx = _context(f)
        node = ControllerNode(context=ctx)
        got = []
        pub = node.pub_cmd.publish
        node.pub_cmd.publish = lambda raw: (got.append((time.monotonic(), CommandWire.decode(raw)[5])), pub(raw))
        return ctx, node, got

    def now_s(node):
        return node.get_clock().now().nanoseconds * 1e-9

    import rclpy
    # a bad sample: the safe command answers that very sample
    for label, fault in (("a NaN angle", {"angle": math.nan}), ("a pressure flagged invalid", {"p1_valid": False}),
                         ("a stamp from the future", None)):
        times = []
        ctx, node, got = fresh()
        for i in range(repeats):
            node.on_reset(Trigger.Request(), Trigger.Response())
            base = 10 * i
            for k in range(base, base + 5):
                node.on_sensor(_stamped(convert, dataclasses.replace(good, k=k), now_s(node)))
            m = dataclasses.replace(good, k=base + 5, **(fault or {}))
            msg = _stamped(convert, m, now_s(node) + (1.0 if fault is None else 0.0))
            t0 = time.monotonic()
            node.on_sensor(msg)
            t1, safe = got[-1]
            assert safe, label
            times.append(1e3 * (t1 - t0))
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        out[f"controller: {label}"] = {"detector": "controller guard", "bound_ms": 0.0, "n": len(times),
                                       "p50_ms": percentile(times, 50), "max_ms": max(times),
                                       "fault": ["the same sample"]}
    # the actuator reports a stop: the next sample gets the safe value (integrators frozen)
    times = []
    ctx, node, got = fresh()
    for i in range(repeats):
        st = ActuatorStatus()
        st.state = ActuatorStatus.ACTIVE
        node.on_actuator_status(st)
        base = 10 * i
        for k in range(base, base + 3):
            node.on_sensor(_stamped(convert, dataclasses.replace(good, k=k), now_s(node)))
        st.state, st.source, st.fault = ActuatorStatus.FAULT, "bridge", "bench"
        t0 = time.monotonic()
        node.on_actuator_status(st)
        node.on_sensor(_stamped(convert, dataclasses.replace(good, k=base + 3), now_s(node)))
        t1, safe = got[-1]
        assert safe
        times.append(1e3 * (t1 - t0))
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    out["controller: ActuatorStatus fault -> hold"] = {"detector": "controller", "bound_ms": 0.0, "n": len(times),
                                                       "p50_ms": percentile(times, 50), "max_ms": max(times),
                                                       "fault": ["the next sample (1 ms at 1 kHz) + this"]}
    # the sensor stream stops: ERROR on /diagnostics
    times = []
    ctx, node, got = fresh()
    seen = []
    dpub = node.pub_diag.publish
    node.pub_diag.publish = lambda arr: (seen.extend((time.monotonic(), st.message) for st in arr.status), dpub(arr))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()
    spin = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.005) for _ in iter(stop.is_set, True)],
                            daemon=True)
    spin.start()
    k = 0
    for i in range(repeats):
        for _ in range(20):
            with node.loop_lock:
                node.on_sensor(_stamped(convert, dataclasses.replace(good, k=k), now_s(node)))
            k += 1
            time.sleep(0.001)
        t0 = node.last_arrival
        n0 = len(seen)
        if not _wait(lambda: any("no sensor" in m for _t, m in seen[n0:]), 10.0):
            raise RuntimeError("no diagnostics for a silent sensor stream")
        t1 = next(t for t, m in seen[n0:] if "no sensor" in m)
        times.append(1e3 * (t1 - t0))
    stop.set()
    spin.join(timeout=2)
    ex.shutdown()
    out["controller: sensor stream stops -> /diagnostics ERROR"] = {
        "detector": "controller", "bound_ms": 1e3 * node.stack.guard.p.sensor_timeout + 10.0, "n": len(times),
        "p50_ms": percentile(times, 50), "max_ms": max(times), "fault": ["guard.sensor_timeout + the 10-ms check"]}
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return out


def _stamped(convert, m, stamp_s):
    """The SensorState CDR bytes a raw loop subscription hands to ControllerNode.on_sensor."""
    from ehs_ros.wire import SensorWire
    return SensorWire().encode(m, stamp_s)


# ------------------------------------------------------------------------------- the real-time plant
def plant_cases(repeats: int, tmp: Path) -> dict:
    import yaml

    from ehs_core.files import find_config
    from ehs_core.yamlio import safe_load
    from ehs_msgs.msg import ActuatorCommand
    from ehs_plant_sim.plant_node import PlantNode
    from rclpy.serialization import serialize_message
    from std_srvs.srv import Trigger
    import rclpy
    with open(find_config("scenarios/ch6a_esmobc.yaml")) as fh:
        doc = safe_load(fh)
    doc["/**"]["ros__parameters"]["run"].update(mode="realtime", duration=600.0, window_t0=1.0, window_t1=600.0)
    f = tmp / "plant.yaml"
    f.write_text(yaml.safe_dump(doc, sort_keys=False))
    ctx = _context(f)
    node = PlantNode(context=ctx)
    applied = []
    adv = node.sim.advance
    node.sim.advance = lambda u: (applied.append((time.monotonic(), u)), adv(u))
    th = threading.Thread(target=node.realtime_loop, daemon=True)
    th.start()
    times = []
    msg = ActuatorCommand()
    msg.mode, msg.value = ActuatorCommand.MODE_PUMP_SPEED, 50.0
    try:
        for _ in range(repeats):
            node.on_reset(Trigger.Request(), Trigger.Response())
            for _ in range(30):
                msg.sample = node.sim.k
                node.on_command(serialize_message(msg))
                time.sleep(0.001)
            t0 = node.t_command
            if not _wait(lambda: node.latched, 10.0):
                raise RuntimeError("the sim plant's watchdog did not trip")
            _wait(lambda: applied[-1][1] == 0.0 and applied[-1][0] > t0, 5.0)
            t1 = next(t for t, u in applied if t > t0 and u == 0.0)
            times.append(1e3 * (t1 - t0))
    finally:
        node.done = True
        th.join(timeout=10)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return {"sim plant (real time): commands stop -> input 0": {
        "detector": "plant sim", "bound_ms": 1e3 * node.ls.command_timeout + 1.0, "n": len(times),
        "p50_ms": percentile(times, 50), "max_ms": max(times), "fault": ["lockstep.command_timeout + one tick"]}}


# ------------------------------------------------------------------------------------ the recorder
def recorder_cases(repeats: int, tmp: Path) -> dict:
    """kill -9 of the recorder while 1 kHz of messages flow: ms of data lost (last sent - last in the bag)."""
    import rclpy
    from rosbags.rosbag2 import Reader

    from ehs_msgs.msg import ControllerState
    from ehs_record import bagio
    from ehs_ros import topics

    from .procs import executable
    out = {}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    node = rclpy.create_node("bench_safety_pub", context=ctx)
    pub = node.create_publisher(ControllerState, topics.CONTROLLER_STATE, topics.TELEMETRY)
    ts = bagio.typestore()
    try:
        for storage in ("mcap", "sqlite3"):
            lost = []
            for i in range(repeats):
                bag = tmp / f"bag_{storage}_{i}"
                p = subprocess.Popen([executable("ehs_record", "recorder"), "--ros-args", "-p", f"out:={bag}",
                                      "-p", f"storage:={storage}"], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
                msg = ControllerState()
                sent_at = {}
                k = 0
                t_end = time.monotonic() + 60.0
                # recording has begun once a checkpoint counted a message (a killed recorder's match
                # may linger in DDS for a while: the subscription count alone does not say so)
                while time.monotonic() < t_end and not _recorded(bag):
                    msg.sample = k
                    pub.publish(msg)
                    sent_at[k] = time.monotonic()
                    k += 1
                    time.sleep(0.001)
                if not _recorded(bag):
                    p.kill()
                    raise RuntimeError("the recorder records nothing")
                t_end = time.monotonic() + 1.0 + 0.25 * (i % 4) / 4      # kills at varied checkpoint phases
                while time.monotonic() < t_end:
                    msg.sample = k
                    pub.publish(msg)
                    sent_at[k] = time.monotonic()
                    k += 1
                    time.sleep(0.001)
                t_kill = time.monotonic()
                os.kill(p.pid, signal.SIGKILL)
                p.wait()
                last = -1
                with Reader(bag) as r:
                    for c, _t, raw in r.messages():
                        last = max(last, ts.deserialize_cdr(raw, c.msgtype).sample)
                lost.append(1e3 * (t_kill - sent_at[last]))
            out[f"recorder killed (kill -9), {storage}"] = {
                "detector": "recorder", "bound_ms": 500.0, "n": len(lost), "p50_ms": percentile(lost, 50),
                "max_ms": max(lost), "fault": ["data lost before the kill; checkpoint every 0.25 s"]}
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return out


def _recorded(bag: Path) -> bool:
    """A checkpoint has counted a message (metadata.yaml's first message_count; no YAML parse: this is
    polled between messages)."""
    import re
    try:
        m = re.search(r"^  message_count: (\d+)", (bag / "metadata.yaml").read_text(), re.M)
    except OSError:
        return False
    return bool(m) and int(m.group(1)) > 0


# ------------------------------------------------------------------------------- across processes
PC_STOP = ("a stop command from the PC",)
PROCESS_FAULTS = (
    # (name, what is done, who stops the motor, the reasons the board or the bridge may give)
    ("controller killed (kill -9)", "kill_controller", "bridge -> board", PC_STOP),
    ("controller frozen (SIGSTOP): commands cease", "stop_controller", "bridge -> board", PC_STOP),
    # the board's own watchdogs: commands stop (50 ms), or the heartbeat (200 ms) if it came first
    ("bridge killed (kill -9)", "kill_bridge", "board", ("no MotorCommand", "no PC heartbeat")),
    ("bridge terminated (SIGTERM)", "term_bridge", "bridge -> board", PC_STOP),
    # the board's frames stop, so the controller's commands stop too: both bridge watchdogs are 20 ms
    ("board frozen (SIGSTOP): its frames cease", "stop_board", "bridge", ("sensor timeout", "command watchdog")),
    ("e-stop service over ROS", "estop", "bridge -> board", PC_STOP),
    # the composed loop (rt_loop, source bridge) instead of bridge_node + controller_node: its e-stop is
    # served on a thread of its own (ehs_ros.direct_service), not in the loop's executor spin (issue 36)
    ("e-stop service over ROS, composed loop (rt_loop)", "estop_composed", "bridge -> board", PC_STOP),
    # the board's own (issue 28): from the injection to the motor power output open (the relay in the
    # MD03's supply: no I2C needed) and, for a reset, to the boot's MD03 stop
    ("board: I2C to the MD03 fails", "fault:i2c", "board (power output)", ("motor power open",)),
    ("board: hardwired e-stop chain opens", "fault:estop", "board (power output)", ("motor power open",)),
    ("board: reset mid-run (the MD03 holds its command)", "fault:reset", "board (boot stop)", ("boot",)),
    ("board: main loop hangs (machine.WDT resets it)", "fault:hang", "board (watchdog, boot stop)", ("boot",)),
)


def _sim_board() -> Path | None:
    """firmware/sim_board.py of the checkout (./ehs sets EHS_ROOT; else the working directory's)."""
    for root in (os.environ.get("EHS_ROOT"), os.getcwd()):
        if root and (Path(root) / "firmware" / "sim_board.py").exists():
            return Path(root) / "firmware" / "sim_board.py"
    return None


def _process_bench_file(tmp: Path, channel: str) -> Path:
    """hw_emulated_ch6a_esmobc in real time on a loopcan channel, the board a process of its own, the
    bridge's watchdogs at the protocol's defaults."""
    import yaml
    from ehs_core.files import find_config
    from ehs_core.yamlio import safe_load
    with open(find_config("scenarios/hw_emulated_ch6a_esmobc.yaml")) as fh:
        d = safe_load(fh)
    d["/**"]["ros__parameters"]["run"].update(mode="realtime", duration=120.0, window_t0=1.0, window_t1=2.0)
    br = d["ehs_bridge"]["ros__parameters"]
    br["can"] = {"interface": "loopcan", "channel": channel}
    br["emulator"] = {"enabled": False}
    br["safety"].update(command_timeout=0.02, sensor_timeout=0.02, board_timeout=0.35, rearm_ramp=0.0)
    f = tmp / f"{channel}.yaml"
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    return f


_STOP_PATTERNS = {"board": r"sim_board: \[t=([0-9.]+)\] motor stopped at sample \d+: (.*)",     # sim_board's log
                  "bridge": r"\[(\d+\.\d+)\] \[ehs_bridge\]: motor stopped: (.*)",     # the bridge's latch
                  # the board's own stops: its power output opens; a boot writes the MD03's stop
                  "power": r"sim_board: \[t=([0-9.]+)\] (motor power open) at sample \d+",
                  "boot": r"sim_board: \[t=([0-9.]+)\] (boot [2-9]\d*) \(reset cause"}


def _stops(log: Path, who: str = "board") -> list:
    """[(wall-clock time, reason)] of every motor stop in the board's log ("sim_board: [t=T] motor stopped
    at sample N: REASON"; ``who`` power / boot: the power output opening, a boot after a reset) or the
    bridge's ("[ERROR] [T] [ehs_bridge]: motor stopped: REASON")."""
    import re
    pat = re.compile(_STOP_PATTERNS[who])
    return [(float(m.group(1)), m.group(2)) for m in map(pat.search, log.read_text(errors="replace").splitlines()) if m]


def _stop_lines(log: Path, after: float, who: str):
    """(time, reason) of the first stop at or after ``after``, or None."""
    return next((x for x in _stops(log, who) if x[0] >= after), None)


def _last_event(log: Path) -> str:
    ev = [("driven" if "motor driven" in x else "stopped") for x in log.read_text(errors="replace").splitlines()
          if "motor driven" in x or "motor stopped" in x]
    return ev[-1] if ev else ""


def _self_trip(blog: Path, blogb: Path) -> str:
    """The first stop of the run that was not the controller's own stop command (inside the MD03 dead
    band): the board's watchdog or the bridge's latch tripped, "" if none."""
    own = [r for _t, r in _stops(blog) if "a stop command from the PC" not in r]
    if own:
        return own[0]
    latch = _stop_lines(blogb, 0.0, "bridge")
    return f"the bridge's latch: {latch[1]}" if latch else ""


def process_trial(tmp: Path, action: str, log=print) -> tuple[float, str, str]:
    """One fault injected into the three-process bench (firmware/sim_board.py --realtime, bridge_node,
    controller_node on loopcan): (ms from the injection to the stop, who saw it, its reason).  A run
    that stopped by itself before the injection (a stall of this VM tripping a 20-ms watchdog) is
    started again, twice at most."""
    from . import procs
    board_py = _sim_board()
    for attempt in range(3):
        channel = f"psafety_{uuid.uuid4().hex[:8]}"
        f = _process_bench_file(tmp, channel)
        env = dict(os.environ, EHS_LOOPCAN_DIR=str(tmp / f"loopcan_{channel}"))
        blog, clog, blogb = tmp / f"board_{channel}.log", tmp / f"c_{channel}.log", tmp / f"b_{channel}.log"
        ps = {}
        try:
            fault_file = tmp / f"fault_{channel}"
            ps["board"] = procs.popen_logged([sys.executable, str(board_py), str(f), "--interface", "loopcan",
                                              "--channel", channel, "--realtime", "--seconds", "120", "--fault-file",
                                              str(fault_file)], blog, env=env)
            if action == "estop_composed":      # one process: bridge + observer + controller (its log: blogb)
                ps["loop"] = procs.popen_logged([procs.executable("ehs_bringup", "rt_loop"), "--ros-args",
                                                 "--params-file", str(f), "-p", "ehs_rt:source:=bridge"], blogb, env=env)
            else:
                ps["controller"] = procs.popen_logged([procs.executable("ehs_controllers", "controller_node"),
                                                       "--ros-args", "--params-file", str(f)], clog, env=env)
                ps["bridge"] = procs.popen_logged([procs.executable("ehs_hw_bridge", "bridge_node"), "--ros-args",
                                                   "--params-file", str(f)], blogb, env=env)
            if not _wait(lambda: "motor driven" in blog.read_text(errors="replace") or _self_trip(blog, blogb), 60.0):
                raise RuntimeError(f"the three-process bench did not start: {blog.read_text()[-500:]}")
            if "motor driven" not in blog.read_text(errors="replace"):
                # latched before it ever drove (CI: a stall of the VM tripped a 20-ms watchdog 81 ms after the
                # board's power came on): that run tripped by itself, as one that trips after driving
                log(f"ehs bench-safety: {action}: the run tripped by itself before it drove "
                    f"({_self_trip(blog, blogb)}); again")
                continue
            time.sleep(1.0)                                   # the loop runs
            # a trip before the injection (a stall of this VM past a 20-ms watchdog): start again.  The
            # controller's own stop commands (inside the MD03 dead band) are not trips.
            if (trip := _self_trip(blog, blogb)):
                log(f"ehs bench-safety: {action}: the run tripped by itself before the injection ({trip}); again")
                continue
            cli = None
            if action in ("estop", "estop_composed"):   # the e-stop client, started and connected before the instant
                cli = subprocess.Popen([sys.executable, "-c", _ESTOP], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True, env=env)
                ps["estop"] = cli
                if cli.stdout.readline().strip() != "ready":
                    raise RuntimeError(f"the e-stop client did not connect: {cli.communicate(timeout=30)[1][-500:]}")
            # inject while the motor turns (a stop of a stopped motor is not logged)
            # (30 s: near its set point the controller's commands cross the MD03 dead band now and then, and a
            # CI run polled 'stopped' for 10 s of a composed loop that drove between its stops)
            if not _wait(lambda: _last_event(blog) == "driven", 30.0):
                # a watchdog trip while the e-stop client connected (a stall of this VM) latches the
                # motor off: that run tripped by itself too; a motor stopped on the controller's
                # commands alone for 10 s is a fault of the bench
                if (trip := _self_trip(blog, blogb)):
                    log(f"ehs bench-safety: {action}: the run tripped by itself before the injection ({trip}); again")
                    continue
                raise RuntimeError(f"{action}: the motor does not turn: {blog.read_text()[-500:]}")
            who = "bridge" if action == "stop_board" else "board"
            if action.startswith("fault:"):
                what = action.split(":", 1)[1]
                who = "boot" if what in ("reset", "hang") else "power"
                n0 = len(blog.read_text(errors="replace"))
                fault_file.with_suffix(".tmp").write_text(what)
                fault_file.with_suffix(".tmp").replace(fault_file)       # whole, at once
                pat = re.compile(r"sim_board: \[t=([0-9.]+)\] injected " + re.escape(what))
                if not _wait(lambda: pat.search(blog.read_text(errors="replace")[n0:]) is not None, 10.0):
                    raise RuntimeError(f"{action}: the board did not take the fault: {blog.read_text()[-500:]}")
                t0 = float(pat.search(blog.read_text(errors="replace")[n0:]).group(1))
                if not _wait(lambda: _stop_lines(blog, t0, who) is not None, 5.0):
                    raise RuntimeError(f"{action}: no {who} after the injection: {blog.read_text()[-800:]}")
                t1, reason = _stop_lines(blog, t0, who)
                return 1e3 * max(t1 - t0, 0.0), who, reason
            t0 = time.time()
            if action == "kill_controller":
                ps["controller"].send_signal(signal.SIGKILL)
            elif action == "stop_controller":
                ps["controller"].send_signal(signal.SIGSTOP)
            elif action == "kill_bridge":
                ps["bridge"].send_signal(signal.SIGKILL)
            elif action == "term_bridge":
                ps["bridge"].send_signal(signal.SIGTERM)
            elif action == "stop_board":
                ps["board"].send_signal(signal.SIGSTOP)
            elif action in ("estop", "estop_composed"):
                out, err = cli.communicate("go\n", timeout=60)
                if cli.returncode != 0:
                    raise RuntimeError(f"e-stop call failed: {err[-500:]}")
                t0 = float(out.split()[-1])                   # the instant the request went out
            logf = blogb if who == "bridge" else blog
            if not _wait(lambda: _stop_lines(logf, t0 - 1e-3, who) is not None, 5.0):
                # the motor can have stopped on a command of the controller's (inside the dead band)
                # between the check above and the injection: a stop of a stopped motor is not logged
                log(f"ehs bench-safety: {action}: no stop logged by the {who} after the injection "
                    f"(last event: {_last_event(blog)}); again")
                continue
            t1, reason = _stop_lines(logf, t0 - 1e-3, who)
            return 1e3 * max(t1 - t0, 0.0), who, reason
        finally:
            for p in ps.values():
                if p.poll() is None:
                    p.send_signal(signal.SIGCONT)
                    p.send_signal(signal.SIGINT)
            for p in ps.values():
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    raise RuntimeError(f"{action}: three trials in a row tripped by themselves or saw no stop")


# the e-stop client: a process of its own (a private DDS participant), printing when it sent the request
_ESTOP = r"""
import sys, time, rclpy
from std_srvs.srv import Trigger
rclpy.init()
n = rclpy.create_node("bench_safety_estop")
c = n.create_client(Trigger, "/ehs_bridge/estop")
assert c.wait_for_service(timeout_sec=30), "no /ehs_bridge/estop"
print("ready", flush=True)
sys.stdin.readline()
t0 = time.time()
f = c.call_async(Trigger.Request())
rclpy.spin_until_future_complete(n, f, timeout_sec=30)
assert f.done() and f.result().success, "the e-stop was refused"
print(t0)
"""


def process_cases(repeats: int, tmp: Path, case: str = "") -> dict:
    """Each fault across the process boundary, ``repeats`` times (docs/can_protocol.md's bounds);
    ``case``: only the faults whose name contains it."""
    if _sim_board() is None:
        print("ehs bench-safety: processes: firmware/sim_board.py not found (run it from the checkout): skipped",
              file=sys.stderr)
        return {}
    bounds = {"kill_controller": 20.0, "stop_controller": 20.0, "kill_bridge": 50.0, "term_bridge": 0.0,
              "stop_board": 20.0, "estop": 0.0, "estop_composed": 5.0, "fault:i2c": 1.0, "fault:estop": 1.0, "fault:reset": 1.0,
              "fault:hang": 51.0}
    out = {}
    for name, action, detector, _reason in PROCESS_FAULTS:
        if case and case not in name:
            continue
        times, reasons = [], set()
        for _ in range(repeats):
            ms, _who, reason = process_trial(tmp, action, lambda s: print(s, file=sys.stderr))
            times.append(ms)
            reasons.add(reason.split(":")[0].split(" for ")[0])
        out[f"processes: {name}"] = {"detector": detector, "bound_ms": bounds[action],
                                     "n": len(times), "p50_ms": percentile(times, 50), "max_ms": max(times),
                                     "fault": sorted(reasons)}
    return out


# -------------------------------------------------------------------------------------------- report
def report(res: dict) -> str:
    rows = ["| fault | detected by | bound | median | max | n |", "|---|---|---:|---:|---:|---:|"]
    for name, r in res["cases"].items():
        bound = "at once" if r["bound_ms"] == 0.0 else f"{r['bound_ms']:g} ms"
        rows.append(f"| {name} | {r['detector']} | {bound} | {r['p50_ms']:.2f} ms | {r['max_ms']:.2f} ms | {r['n']} |")
    head = (f"Measured by `./ehs bench-safety --repeats {res['repeats']}` on {res['machine']} "
            f"({res['date']}): from the injected fault to the safe output as the actuator sees it (the bridge: "
            "the first stop frame on the bus; the controller: the safe command handed to its publisher; the sim "
            "plant: the input it integrates; the recorder: the data a kill loses). \"bound\" is the design's: "
            "a configured timeout, or at once (the faulty frame or sample itself).\n\n")
    return head + "\n".join(rows) + "\n"


def _into(doc: Path, table: str) -> int:
    text = doc.read_text()
    begin, end = "<!-- safety-bench:begin", "<!-- safety-bench:end -->"
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        print(f"ehs bench-safety: {doc} has no safety-bench markers", file=sys.stderr)
        return 2
    i = text.index("\n", i) + 1
    doc.write_text(text[:i] + "\n" + table + "\n" + text[j:])
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs bench-safety", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=20, help="injections per fault (default: %(default)s)")
    ap.add_argument("--only", choices=("bridge", "controller", "plant", "recorder", "processes"), action="append",
                    help="measure only these groups (repeatable)")
    ap.add_argument("--case", default="", metavar="TEXT",
                    help="processes: only the faults whose name contains TEXT, each --repeats times (without it "
                         "at most 3: every trial starts the three processes); e.g. 'composed loop' for the e-stop "
                         "through rt_loop")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--report", metavar="RESULT.json", default=None,
                    help="print the markdown table of a saved --json result and exit")
    ap.add_argument("--into", metavar="DOC.md", default=None,
                    help="with --report: replace the table between the safety-bench markers of DOC.md")
    a = ap.parse_args(argv)
    if a.report:
        table = report(json.loads(Path(a.report).read_text()))
        if a.into:
            return _into(Path(a.into), table)
        print(table, end="")
        return 0
    if a.repeats < 1:
        print("ehs bench-safety: --repeats must be >= 1", file=sys.stderr)
        return 2
    from .experiment import isolate_graph
    isolate_graph(lambda s: print(s, file=sys.stderr))
    if a.case and a.only != ["processes"]:
        print("ehs bench-safety: --case selects process trials: give it with --only processes", file=sys.stderr)
        return 2
    if a.case and not any(a.case in name for name, *_ in PROCESS_FAULTS):
        print(f"ehs bench-safety: --case {a.case!r}: no process fault's name contains it (have: "
              f"{'; '.join(name for name, *_ in PROCESS_FAULTS)})", file=sys.stderr)
        return 2
    groups = a.only or ["bridge", "controller", "plant", "recorder", "processes"]
    fns = {"bridge": bridge_cases, "controller": controller_cases, "plant": plant_cases,
           "recorder": recorder_cases, "processes": process_cases}
    cases, errors = {}, {}
    with tempfile.TemporaryDirectory(prefix="ehs_bench_safety_") as d:
        for g in groups:
            print(f"ehs bench-safety: {g} ...", file=sys.stderr)
            # the recorder's and the processes' trials start processes each: fewer of them
            n = a.repeats if g not in ("recorder", "processes") or a.case else \
                min(a.repeats, 8 if g == "recorder" else 3)
            try:
                cases.update(fns[g](max(1, n), Path(d), a.case) if g == "processes" else fns[g](max(1, n), Path(d)))
            except Exception as e:  # noqa: BLE001 - a group that fails loses neither the others' figures nor its reason
                errors[g] = f"{type(e).__name__}: {e}"
                print(f"ehs bench-safety: {g} FAILED: {errors[g]}", file=sys.stderr)
    import platform
    res = {"repeats": a.repeats, "machine": f"{platform.node()} ({os.cpu_count()} CPUs, {platform.python_version()})",
           "date": time.strftime("%Y-%m-%d"), "cases": cases}
    if errors:
        res["errors"] = errors
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(report(res), end="")
        for g, e in errors.items():
            print(f"\n{g}: FAILED: {e}")
    return 1 if errors else 0


if __name__ == "__main__":
    raise SystemExit(main())
