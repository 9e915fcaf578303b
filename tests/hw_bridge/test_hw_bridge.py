"""Issue 5: the CAN protocol, the bridge's safety logic, the bench emulator, and the bridge node."""
from __future__ import annotations

import math
import random
import signal
import subprocess
import time

import pytest
import yaml

from ehs_hw_bridge.core import ACTIVE, FAULT, BridgeCore, BridgeParams, SafetyParams
from ehs_hw_bridge.protocol import CanParams, Codec, FrameError

CODEC = Codec(CanParams())


# ------------------------------------------------------------------ codec, byte-level fixtures
@pytest.mark.parametrize("name, values, hexbytes", [
    ("MotorCommand", {"Direction": 1, "Speed": 100, "Acceleration": 0, "Sequence": 7}, "fd640007"),
    ("MotorCommand", {"Direction": 2, "Speed": 243, "Acceleration": 5, "Sequence": 255}, "fef305ff"),
    ("MotorCommand", {"Direction": 0, "Speed": 0, "Acceleration": 0, "Sequence": 0}, "fc000000"),
    ("EncoderCounts", {"Counts": -5, "Sample": 3}, "fbffffff0300"),
    ("EncoderCounts", {"Counts": 20000, "Sample": 65535}, "204e0000ffff"),
    ("Pressures", {"P1Current": 12.0, "P2Current": 4.0, "P1": 1.25e7, "P2": 0.0}, "e02ea00fd4300000"),
    ("HeartbeatPC", {"Counter": 9, "State": 2}, "0902"),
    # protocol 2 (the firmware's byte fixtures, firmware/tests/fw_cases.py)
    ("HeartbeatBoard", {"Counter": 7, "State": 3, "BootId": 0xBEEF, "ResetCause": 3}, "0703efbe03"),
    ("BoardStatus", {"CurrentLimit": 1, "OverTemperature": 0, "Busy": 0, "MotorPower": 1, "EstopOpen": 0,
                     "Temperature": 41, "MotorCurrent": 25.5, "Counter": 9, "CommandSequence": 200, "Fault": 3,
                     "I2CErrors": 1, "LateSamples": 3}, "e929ff09c8030103"),
    ("EncoderIndex", {"Counts": -20000, "Edges": 2}, "e0b1ffff0200"),
])
def test_codec_round_trips_on_byte_fixtures(name, values, hexbytes):
    arb, data = CODEC.encode(name, values)
    assert data.hex() == hexbytes
    got_name, got = CODEC.decode(arb, bytes.fromhex(hexbytes))
    assert got_name == name
    assert got == pytest.approx(values)


def test_the_fast_codec_is_cantools_for_every_frame():
    """protocol.FastFrame (the loop's path) against cantools' own encode/decode, both ways, for every
    frame of the DBC: random in-range values, random payloads, the range limits, and out-of-range
    values that strict cantools refuses."""
    import random

    from cantools.database import EncodeError
    rnd = random.Random(5)
    assert set(CODEC.fast) == set(CODEC.msgs)                   # every frame of ehs_bench.dbc takes the fast path
    for name, msg in CODEC.msgs.items():
        fast = CODEC.fast[name]
        for i in range(300):
            vals = {}
            for sig in msg.signals:
                lo, hi = sig.minimum, sig.maximum
                if i < 2:
                    v = lo if i == 0 else hi
                else:
                    v = rnd.uniform(lo, hi)
                raw = sig.conversion.scaled_to_raw(v)
                vals[sig.name] = sig.conversion.raw_to_scaled(raw, False)   # a value the field can hold
            assert fast.encode(vals) == bytes(msg.encode(vals, scaling=True, padding=True, strict=True)), (name, vals)
            payload = bytes(rnd.randrange(256) for _ in range(msg.length))
            assert fast.decode(payload) == msg.decode(payload, decode_choices=False, scaling=True), (name, payload)
        for sig in msg.signals:
            for bad in (sig.minimum - 1, sig.maximum + 1):
                vals = {x.name: x.minimum for x in msg.signals}
                vals[sig.name] = bad
                with pytest.raises(EncodeError):
                    msg.encode(vals, scaling=True, padding=True, strict=True)
                with pytest.raises(EncodeError):
                    fast.encode(vals)
        with pytest.raises(EncodeError):
            fast.encode({})


def test_ids_come_from_yaml():
    c = Codec(CanParams(id_command=0x210, id_encoder=0x211))
    arb, _ = c.encode("MotorCommand", {"Direction": 0, "Speed": 0, "Acceleration": 0, "Sequence": 0})
    assert arb == 0x210 and c.decode(0x211, bytes(6))[0] == "EncoderCounts"
    from ehs_core.params import ConfigError
    with pytest.raises(ConfigError, match="distinct"):
        CanParams(id_command=0x180)


def test_bad_frames_raise_a_typed_error():
    with pytest.raises(FrameError) as e:
        CODEC.decode(0x7FF, b"\x00")
    assert e.value.kind == "unknown_id"
    with pytest.raises(FrameError) as e:
        CODEC.decode(0x180, b"\x00\x00")
    assert e.value.kind == "wrong_dlc"


# ------------------------------------------------------------------ safety logic, simulated time
def enc(counts, sample):
    return CODEC.encode("EncoderCounts", {"Counts": counts, "Sample": sample})


def pres(mA1, mA2):
    return CODEC.encode("Pressures", {"P1Current": mA1, "P2Current": mA2, "P1": 0.0, "P2": 0.0})


def board_hb(state=1, boot=1, cause=1, counter=1):
    """HeartbeatBoard of a board that booted once (boot id ``boot``) and says ``state``."""
    return CODEC.encode("HeartbeatBoard", {"Counter": counter, "State": state, "BootId": boot, "ResetCause": cause})


def is_stop(frame):
    arb, data = frame
    name, v = CODEC.decode(arb, data)
    return name == "MotorCommand" and v["Direction"] == 0 and v["Speed"] == 0


def running_core(**safety):
    """An active core after 10 ms of normal traffic (no re-arm ramp: these tests are about other rules;
    tests/safety has the ramp's)."""
    safety.setdefault("rearm_ramp", 0.0)
    core = BridgeCore(BridgeParams(safety=SafetyParams(**safety)), CODEC)
    core.on_frame(*board_hb(1), 0.0)                           # the board has heard the PC: state ok
    core.activate(0.0)
    for k in range(10):                                        # 10 ms of normal traffic at 1 kHz
        t = k * 1e-3
        core.on_frame(*enc(1000 + k, k), t)
        core.on_frame(*pres(8.0, 6.0), t)
        frame, _ = core.command(50.0, t)
        assert not is_stop(frame)
        core.tick(t)
    return core


def first_stop_after(core, t0, feed, horizon=0.1, tick=2e-3):
    """Advance simulated time in tick steps from t0, calling feed(t); return the time of the first stop frame."""
    t = t0
    while t < t0 + horizon:
        frames = feed(t) + core.tick(t)
        if any(is_stop(f) for f in frames):
            return t
        t += tick
    return None


@pytest.mark.parametrize("fault", ["command", "sensor"])
def test_silence_stops_the_motor_within_20_ms(fault):
    core = running_core(command_timeout=0.02, sensor_timeout=0.02)
    last = 9e-3

    def feed(t):
        out = []
        if fault == "sensor":                                  # commands go on, the encoder falls silent
            frame, _ = core.command(50.0, t)
            out.append(frame)
        else:                                                  # the board streams on, commands stop
            _m, fr = core.on_frame(*enc(1000, int(t * 1e3)), t)
            out += fr
            _m, fr = core.on_frame(*pres(8.0, 6.0), t)
            out += fr
        return [f for f in out if f is not None]
    t_stop = first_stop_after(core, last + 1e-3, feed)
    assert t_stop is not None and t_stop - (last + 0.02) <= 0.02
    assert core.state == FAULT and ("watchdog" if fault == "command" else "sensor") in core.fault
    if fault == "sensor":
        assert core.p_valid == (False, False)
    frame, _ = core.command(50.0, t_stop + 1e-3)               # latched: commands go out as stop
    assert is_stop(frame)


def _slow_lockstep(core, k0: int, k1: int, wall_per_sample: float, heartbeats: bool) -> None:
    """Samples k0..k1 of a lockstep run that the machine slows to ``wall_per_sample`` s each, the board's
    heartbeat every 100 samples (the emulated board's clock is the run's) unless ``heartbeats`` is false."""
    for k in range(k0, k1):
        t = k * wall_per_sample
        if heartbeats and k % 100 == 0:
            core.on_frame(*board_hb(1), t)
        core.on_frame(*enc(1000, k), t)
        core.on_frame(*pres(8.0, 6.0), t)
        core.command(10.0, t)
        core.tick(t)


@pytest.mark.parametrize("sample_clock", [False, True])
def test_in_lockstep_the_board_watchdog_counts_the_runs_samples(sample_clock):
    """Issue 36, item 4: a lockstep run through the emulated board, slowed to 10 ms of wall time a sample
    (a ros2 CLI call beside it), tripped 'board heartbeat: none for ...' although the board sent its
    heartbeat every 100 of the run's samples.  With the run's sample clock it does not trip; a board that
    samples on but stops its heartbeat still trips, after board_timeout of the run's samples."""
    core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.0, command_timeout=5.0, sensor_timeout=5.0)),
                      CODEC, dt=1e-3)
    core.sample_clock = sample_clock
    core.on_frame(*board_hb(1), 0.0)
    core.activate(0.0)
    _slow_lockstep(core, 0, 600, 0.01, heartbeats=True)
    if not sample_clock:
        assert core.state == FAULT and "board heartbeat: none for" in core.fault, core.fault   # the old judgment
        return
    assert core.state == ACTIVE, core.fault
    _slow_lockstep(core, 600, 1000, 0.01, heartbeats=False)        # the heartbeat stops, the samples go on
    assert core.state == FAULT and "board heartbeat: none for 35" in core.fault and "run's samples" in core.fault, \
        core.fault


def test_out_of_range_angle_over_pressure_and_estop_stop_at_once():
    core = running_core(angle_max=0.5)
    counts = int(0.6 * core.cpr)
    _m, frames = core.on_frame(*enc(counts, 10), 0.011)
    assert frames and is_stop(frames[0]) and "angle limit" in core.fault
    core = running_core(pressure_max=1.2e7)
    _m, frames = core.on_frame(*pres(4.0 + 16.0 * 1.3e7 / 2.5e7, 6.0), 0.011)
    assert frames and is_stop(frames[0]) and "pressure limit" in core.fault
    core = running_core()
    frame = core.trip("e-stop service", 0.011)
    assert is_stop(frame) and core.state == FAULT
    with pytest.raises(RuntimeError, match="latched"):
        core.activate(0.02)
    assert core.reset() == "e-stop service"
    core.on_frame(*enc(1000, 11), 0.03)                    # the board still streams (activation checks it)
    core.on_frame(*pres(8.0, 6.0), 0.03)
    core.activate(0.03)
    assert core.state == ACTIVE


def test_malformed_frames_are_counted_and_ignored():
    core = running_core()
    rng = random.Random(1)
    core.on_frame(0x180, b"\x00\x01", 0.02)                          # wrong DLC
    core.on_frame(0x555, b"\x01\x02\x03", 0.02)                      # unknown ID
    for _ in range(20):                                              # garbage with a plausible DLC
        core.on_frame(0x181, bytes(rng.randrange(256) for _ in range(8)), 0.02)
    core.on_frame(*enc(1234, 500), 0.021)                            # a counter that jumps
    m, _ = core.on_frame(*pres(8.0, 6.0), 0.021)
    assert core.bad["wrong_dlc"] == 1 and core.bad["unknown_id"] == 1 and core.bad["counter_jump"] == 1
    assert m.k == 500 and core.state in (ACTIVE, FAULT)
    # garbage currents read as transmitter faults, never as pressures
    assert all(isinstance(v, bool) for v in core.p_valid)


def test_a_sample_is_published_once_encoder_and_pressures_are_in():
    core = BridgeCore(BridgeParams(), CODEC)
    m, _ = core.on_frame(*enc(100, 0), 0.0)
    assert m is None                                                 # waits for the Pressures frame
    m, _ = core.on_frame(*pres(12.0, 4.0), 0.0)
    assert m.k == 0 and m.encoder_counts == 100 and m.p1 == pytest.approx(1.25e7) and m.p1_valid and m.p2_valid
    assert m.angle == pytest.approx(100 / core.cpr)


def test_pump_speed_goes_out_through_the_md03_mapping():
    core = running_core()
    frame, sat = core.command(-400.0, 0.02)
    name, v = CODEC.decode(*frame)
    assert v["Direction"] == 2 and v["Speed"] == 243 and sat
    frame, _ = core.command(0.2, 0.021)                             # inside the dead band
    assert is_stop(frame)


# ------------------------------------------------------------------ the emulator alone
def test_emulator_plays_the_board_on_the_virtual_bus():
    """The bench emulator is the firmware's board (ehs_hw_bridge.board_model): it boots with the stop,
    says HeartbeatBoard State 0 until it hears the PC, drives the MD03 model only for an active PC,
    and in lockstep sends sample k+1 once the command answering sample k is applied."""
    import threading

    import can

    from ehs_core.files import find_config
    from ehs_runtime.scenario import load_scenario
    from ehs_hw_bridge.board_model import run_board
    from ehs_hw_bridge.emulator import emulated_board
    scn = load_scenario(str(find_config("scenarios/ch6a_esmobc.yaml")))
    a = can.Bus(interface="virtual", channel="emu_test")
    b = can.Bus(interface="virtual", channel="emu_test")

    def send(i, d):
        a.send(can.Message(arbitration_id=i, data=d, is_extended_id=False))
    board = emulated_board(scn.plant, send)
    stop = threading.Event()
    for n, st in ((1, 1), (2, 2)):                     # the PC: idle (it has heard the boot), then active
        arb, data = CODEC.encode("HeartbeatPC", {"Counter": n, "State": st})
        b.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
    th = threading.Thread(target=run_board, args=(board, a, 3, 1e-3, True, stop), daemon=True)
    th.start()
    samples, states = [], []
    t0 = time.monotonic()
    while len(samples) < 3 and time.monotonic() - t0 < 10:
        m = b.recv(timeout=0.5)
        if m is None:
            continue
        name, v = CODEC.decode(m.arbitration_id, bytes(m.data))
        if name == "HeartbeatBoard":
            states.append(v["State"])
        if name == "EncoderCounts" and (not samples or v["Sample"] != samples[-1]):
            samples.append(v["Sample"])
            arb, data = CODEC.encode("MotorCommand", {"Direction": 1, "Speed": 100, "Acceleration": 0,
                                                      "Sequence": v["Sample"] & 0xFF})
            b.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
    th.join(timeout=5)
    stop.set()
    a.shutdown(); b.shutdown()
    assert samples == [0, 1, 2]
    assert states[:1] == [1], states                                 # it heard the PC before sample 0
    assert board.hw.regs[0] == 1 and board.hw.regs[2] == 100 and board.hw.power
    assert board.hw.pump_speed() == pytest.approx(100 / (243.0 / 314.0))   # speed register 100 -> rad/s
    assert board.hw.rig.sim.k == 3


# ------------------------------------------------------------------ the bridge node (real processes)
def hw_scenario(tmp_path, duration, log=None, edit=None):
    from conftest import load_doc
    d = load_doc("hw_emulated_ch6a_esmobc.yaml")
    d["/**"]["ros__parameters"]["run"].update(duration=duration, window_t0=duration / 2, window_t1=duration)
    f = tmp_path / "hw.yaml"
    br = d["ehs_bridge"]["ros__parameters"]
    br["emulator"]["scenario"] = str(f)
    if log:
        br["can"]["log_file"] = str(log)
    if edit:
        edit(d)
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    return f


@pytest.mark.ros
def test_closed_loop_through_bridge_and_emulator_tracks_like_the_sim_plant(ros, tmp_path):
    """ESMOBC, Ch. 6 slow trajectory, lockstep over the virtual CAN bus (MD03 speed register and
    encoder counts in the path): M_e within 20 % of the same scenario on the sim plant."""
    from conftest import short_scenario, start_node
    from ehs_runtime.scenario import load_scenario
    from ehs_core.metrics import RAD2DEG, tracking_metrics
    from ehs_runtime.runners import run_offline
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    from conftest import wait_for
    f = hw_scenario(tmp_path, 10.0)
    got = {}
    n = ros.node("hw_collector")
    sub = n.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                lambda m: got.__setitem__(m.sample, m.tracking_error), topics.TELEMETRY)
    try:
        # the controller first, and our reader matched to it, before the bridge starts the run (from our
        # side: its writer may see our reader a moment later, so the run's first samples may miss us; the
        # metrics' window, 5-10 s, must be whole)
        ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
        assert wait_for(lambda: sub.get_publisher_count() >= 1, timeout=20)
        br = start_node("ehs_hw_bridge", "bridge_node", f, log=tmp_path / "b.log")
        assert ctrl.wait(timeout=120) == 0, (tmp_path / "c.log").read_text()[-2000:]
        assert br.wait(timeout=20) == 0, (tmp_path / "b.log").read_text()[-2000:]
    finally:
        ros.drop(n)
    assert set(range(5000, 10001)) <= set(got), (len(got), sorted(set(range(5000, 10001)) - set(got))[:10])
    ks = sorted(got)
    m_hw = tracking_metrics([k * 1e-3 for k in ks], [got[k] for k in ks], 5.0, 10.0).scaled(RAD2DEG)
    sim = load_scenario(short_scenario(tmp_path, duration=10.0, name="ch6a_esmobc.yaml"))
    off = run_offline(sim)
    m_sim = tracking_metrics(off.t, off.e, 5.0, 10.0).scaled(RAD2DEG)
    print(f"\nM_e through bridge + emulator {m_hw.M_e:.4f} deg, sim plant {m_sim.M_e:.4f} deg")
    assert abs(m_hw.M_e - m_sim.M_e) <= 0.2 * m_sim.M_e, (m_hw.M_e, m_sim.M_e)


@pytest.mark.ros
def test_a_run_override_on_the_command_line_reaches_the_in_process_emulator(tmp_path):
    """run.duration given on the command line (the scenario says 30 s) is the emulated run's length
    too: the emulator takes the bridge node's own run.*, not a second copy read from the file
    (issue 17: it ran the file's 30 s and the bridge never ended at 0.5 s)."""
    from conftest import start_node, stop_all
    f = hw_scenario(tmp_path, 30.0)
    over = ("-p", "run.duration:=0.5", "-p", "run.window_t0:=0.25", "-p", "run.window_t1:=0.5")
    ctrl = br = None
    try:
        ctrl = start_node("ehs_controllers", "controller_node", f, *over, log=tmp_path / "c.log")
        br = start_node("ehs_hw_bridge", "bridge_node", f, *over, log=tmp_path / "b.log")
        assert br.wait(timeout=120) == 0, (tmp_path / "b.log").read_text()[-2000:]
        assert ctrl.wait(timeout=60) == 0, (tmp_path / "c.log").read_text()[-2000:]
    finally:
        stop_all(*[p for p in (ctrl, br) if p is not None])
    assert "emulated run ended at sample 500" in (tmp_path / "b.log").read_text()
    assert "plant reports end of run at sample 500" in (tmp_path / "c.log").read_text()


@pytest.mark.ros
def test_sigterm_to_the_bridge_leaves_the_motor_stopped(ros, tmp_path):
    """Mid-run SIGTERM: the last MotorCommand frames on the bus (raw CAN log) are stop frames."""
    import can

    from conftest import start_node, wait_for
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    log = tmp_path / "can.asc"
    f = hw_scenario(tmp_path, 30.0, log=log,
                    edit=lambda d: d["ehs_plant"]["ros__parameters"]["plant"].update(initial_angle=0.5))
    seen = set()
    n = ros.node("sigterm_watch")
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: seen.add(m.sample), topics.TELEMETRY)
    br = start_node("ehs_hw_bridge", "bridge_node", f, log=tmp_path / "b.log")
    ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
    try:
        # start-up, then some seconds of the loop running (2,000 samples answered)
        assert wait_for(lambda: len(seen) >= 2000, timeout=60), f"{len(seen)} samples"
        br.send_signal(signal.SIGTERM)
        assert br.wait(timeout=20) == 0, (tmp_path / "b.log").read_text()[-2000:]
    finally:
        ros.drop(n)
        ctrl.send_signal(signal.SIGINT)
        try:
            ctrl.wait(timeout=20)
        except subprocess.TimeoutExpired:
            ctrl.kill()
    cmds = [m for m in can.ASCReader(str(log)) if m.arbitration_id == 0x100]
    moving = [m for m in cmds if (m.data[0] & 3) != 0 and m.data[1] != 0]
    assert moving, f"the motor never ran: {len(cmds)} commands, {[bytes(m.data).hex() for m in cmds[:5]]}"
    last = cmds[-3:]
    assert all((m.data[0] & 3) == 0 and m.data[1] == 0 for m in last)
    assert cmds.index(last[0]) > cmds.index(moving[-1])


@pytest.mark.ros
def test_missing_can_hardware_is_a_clear_error(tmp_path):
    from conftest import start_node
    f = hw_scenario(tmp_path, 1.0, edit=lambda d: d["ehs_bridge"]["ros__parameters"].update(
        can={"interface": "socketcan", "channel": "can_nonexistent"}, emulator={"enabled": False}))
    p = start_node("ehs_hw_bridge", "bridge_node", f, log=tmp_path / "b.log")
    assert p.wait(timeout=30) == 2
    text = (tmp_path / "b.log").read_text()
    assert "cannot open CAN socketcan:can_nonexistent" in text and "Traceback" not in text


@pytest.mark.ros
def test_estop_service_and_lifecycle_deactivate_send_stop(ros, tmp_path):
    """Node level: commands move the motor; ~/estop stops it and latches (later commands go out as
    stop); ~/reset re-arms; the lifecycle deactivate transition stops it again."""
    import can
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from std_srvs.srv import Trigger

    from conftest import start_node
    from ehs_msgs.msg import ActuatorCommand
    from ehs_ros import topics
    from conftest import call_service, wait_for
    log = tmp_path / "can.asc"

    def edit(d):
        # the firmware's board in this process, in real time: a bridge drives only a board that has said
        # it hears the PC (HeartbeatBoard State 1), so this test needs one on the bus
        d["/**"]["ros__parameters"]["run"]["mode"] = "realtime"
        d["ehs_bridge"]["ros__parameters"].update(safety={"command_timeout": 5.0, "sensor_timeout": 5.0,
                                                          "rearm_ramp": 0.0})   # the ramp has tests of its own
    f = hw_scenario(tmp_path, 30.0, log=log, edit=edit)
    br = start_node("ehs_hw_bridge", "bridge_node", f, log=tmp_path / "b.log")
    n = ros.node("hw_cmd")
    pub = n.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP)
    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 1, timeout=20)
        # commands before activation go out as stop by design: wait until the lifecycle says active
        assert wait_for(lambda: call_service(n, GetState, "/ehs_bridge/get_state", GetState.Request())
                        .current_state.label == "active", timeout=20)

        def send(k, v=100.0):
            m = ActuatorCommand()
            m.sample, m.mode, m.value = k, ActuatorCommand.MODE_PUMP_SPEED, v
            pub.publish(m)
            time.sleep(0.02)
        for k in range(5):
            send(k)
        assert call_service(n, Trigger, "/ehs_bridge/estop", Trigger.Request()).success
        for k in range(5, 8):
            send(k)                                          # latched: these go out as stop
        assert call_service(n, Trigger, "/ehs_bridge/reset", Trigger.Request()).message.startswith("cleared")
        for k in range(8, 11):
            send(k)                                          # moving again
        req = ChangeState.Request()
        req.transition.id = Transition.TRANSITION_DEACTIVATE
        # the commands go on while the call is made: a pause longer than the board's 50-ms MotorCommand
        # watchdog would trip the board first (its latch takes the bridge inactive, and the deactivate is
        # then answered failed - seen when a new client's discovery took that long)
        import threading
        keep, nxt = threading.Event(), [11]
        keep.set()

        def stream():
            while keep.is_set():
                send(nxt[0])
                nxt[0] += 1
        th = threading.Thread(target=stream, daemon=True)
        th.start()
        try:
            assert call_service(n, ChangeState, "/ehs_bridge/change_state", req).success
        finally:
            keep.clear()
            th.join(timeout=5)
        for k in range(nxt[0], nxt[0] + 3):
            send(k)                                          # inactive: stop
        br.send_signal(signal.SIGINT)
        assert br.wait(timeout=20) == 0
    finally:
        ros.drop(n)
        if br.poll() is None:
            br.kill()
    seq = ["run" if (m.data[0] & 3) and m.data[1] else "stop"
           for m in can.ASCReader(str(log)) if m.arbitration_id == 0x100]
    # collapse repeats: run (commands) -> stop (e-stop + latched) -> run (after reset) -> stop (deactivate, exit)
    phases = [s for i, s in enumerate(seq) if i == 0 or s != seq[i - 1]]
    assert phases == ["run", "stop", "run", "stop"], phases
    assert "e-stop service" in (tmp_path / "b.log").read_text()


def test_the_emulated_boards_watchdogs_are_the_firmwares_unless_set_and_a_set_one_takes_effect():
    """emulator.board_command_timeout / board_heartbeat_timeout reach the emulated board's firmware Config;
    the MotorCommand watchdog then trips at the set time, not at the firmware's 50 ms."""
    from ehs_core.files import find_config
    from ehs_fw import logic as fw
    from ehs_fw import protocol as fwp
    from ehs_hw_bridge.bridge_config import EmulatorParams
    from ehs_hw_bridge.emulator import emulated_board
    from ehs_runtime.scenario import load_scenario
    dflt = EmulatorParams().board_config()
    assert (dflt.command_timeout_us, dflt.heartbeat_timeout_us) == (fw.Config.command_timeout_us,
                                                                   fw.Config.heartbeat_timeout_us) == (50000, 200000)
    plant = load_scenario(str(find_config("scenarios/ch6a_esmobc.yaml"))).plant
    for timeout in (0.05, 0.3):
        board = emulated_board(plant, lambda i, d: None, cfg=EmulatorParams(board_command_timeout=timeout).board_config())
        board.boot(0)
        for st in (fwp.PC_IDLE, fwp.PC_ACTIVE):
            board.on_frame(fwp.HEARTBEAT_PC, bytes((0, st)), 0)
        board.on_frame(fwp.MOTOR_COMMAND, fwp.encode_motor_command(1, 100, 0, 0), 0)
        assert board.board.running
        t = 0
        while board.board.running and t < 1_000_000:
            t += 1000
            if t % 50000 == 0:
                board.on_frame(fwp.HEARTBEAT_PC, bytes((0, fwp.PC_ACTIVE)), t)   # heartbeats on, commands off
            board.tick(t)
        assert board.board.fault == fwp.FAULT_COMMAND_TIMEOUT and t == round(timeout * 1e6) + 1000, (timeout, t)
