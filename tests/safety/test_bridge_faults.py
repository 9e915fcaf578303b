"""Rule 4: the bridge is a safety layer of its own, and the rest of the stack hears of its stops.

Two levels.  BridgeCore (ROS-free, simulated time: exact bounds, many cases) gets the frames of a
board with each fault injected.  The node level builds the real BridgeNode in this process on a
private virtual CAN bus with a test "board" on the other end, and the real ControllerNode and
PlantNode; what the node sends on the bus or publishes is what is checked.

Before issue 14: an invalid transmitter current was counted as 0 Pa (nothing tripped), lost Pressures
frames left the last pressures valid for 2 s, the board's own faults were ignored, a valve voltage
went out as rad/s, two controllers could drive one pump, a reset stepped the pump to full speed, the
lifecycle said 'active' during a latch, and the controller wound up to full scale against a stopped
pump."""
import math
import time
import uuid

import pytest

from ehs_hw_bridge.core import ACTIVE, FAULT, INACTIVE, BridgeCore, BridgeParams, SafetyParams
from hw_bridge.test_hw_bridge import CODEC, board_hb, enc, is_stop, pres, running_core


def status(**bits):
    v = {"CurrentLimit": 0, "OverTemperature": 0, "Busy": 0, "MotorPower": 1, "EstopOpen": 0, "Temperature": 40,
         "MotorCurrent": 1.0, "Counter": 1, "CommandSequence": 0, "Fault": 0, "I2CErrors": 0, "LateSamples": 0}
    v.update(bits)
    return CODEC.encode("BoardStatus", v)


def heartbeat(state, counter=1, boot=1):
    return board_hb(state, boot=boot, counter=counter)


def speed_byte(frame):
    arb, data = frame
    name, v = CODEC.decode(arb, data)
    assert name == "MotorCommand"
    return 0 if v["Direction"] == 0 else v["Speed"]


# ------------------------------------------------------------------- invalid transmitter readings
@pytest.mark.parametrize("mA", [0.0, 2.0, 3.5, 21.5, 25.0])
@pytest.mark.parametrize("channel", [0, 1])
def test_an_invalid_transmitter_current_stops_the_pump_at_once(mA, channel):
    core = running_core()
    currents = [8.0, 6.0]
    currents[channel] = mA
    core.on_frame(*enc(1000, 10), 0.010)
    m, frames = core.on_frame(*pres(*currents), 0.010)
    assert frames and is_stop(frames[0]), (mA, core.fault)
    assert core.state == FAULT and f"P{channel + 1}" in core.fault and "mA" in core.fault
    assert m is not None and not (m.p1_valid if channel == 0 else m.p2_valid)
    frame, _ = core.command(50.0, 0.011)
    assert is_stop(frame)                                  # latched


@pytest.mark.parametrize("mA", [3.7, 4.0, 20.0, 20.9])
def test_a_current_inside_the_namur_band_is_a_pressure(mA):
    core = running_core(pressure_max=3.0e7)                # the band's top (20-21 mA) is above the range's end
    core.on_frame(*enc(1000, 10), 0.010)
    m, frames = core.on_frame(*pres(mA, 6.0), 0.010)
    assert not frames and core.state == ACTIVE and m.p1_valid and math.isfinite(m.p1)


# ------------------------------------------------------------------------------ lost Pressures frames
@pytest.mark.parametrize("timeout", [0.01, 0.02, 0.05])
def test_pressures_that_stop_while_the_encoder_goes_on_stop_the_pump_within_the_sensor_timeout(timeout):
    core = running_core(sensor_timeout=timeout)
    t_last = 9e-3                                          # the last Pressures frame
    published, t_stop = [], None
    for i in range(1, 200):
        t = t_last + i * 1e-3
        m, frames = core.on_frame(*enc(1000, 9 + i), t)     # EncoderCounts only
        if m is not None:
            published.append(m)
        cmd, _ = core.command(50.0, t)
        frames = frames + core.tick(t)
        if t_stop is None and (any(is_stop(f) for f in frames) or core.state == FAULT):
            t_stop = t
            break
    # detected at the next sample's EncoderCounts (1 ms), tripped once that is sensor_timeout old
    assert t_stop is not None and t_stop - t_last <= timeout + 3e-3, (t_stop, core.fault)
    assert "Pressures" in core.fault
    # every sample completed without its own Pressures frame carried invalid pressures
    assert published and all(not m.p1_valid and not m.p2_valid for m in published)


def test_a_sample_whose_pressures_are_still_queued_is_not_a_lost_pressures_frame():
    """After a stall of the bridge's own process the board's frames wait in the queue: the EncoderCounts
    of a sample is read 25 ms after the last Pressures, and its own Pressures right behind it.  That is
    no sensor fault (before the fix the watchdog compared the two arrival times and tripped)."""
    core = running_core(sensor_timeout=0.02, command_timeout=5.0)
    t = 0.009 + 0.025                                      # the process stalled for 25 ms
    _m, frames = core.on_frame(*enc(1000, 10), t)
    assert not frames and not any(is_stop(f) for f in core.tick(t)) and core.state == ACTIVE, core.fault
    m, frames = core.on_frame(*pres(8.0, 6.0), t + 1e-5)
    assert m is not None and m.p1_valid and core.state == ACTIVE


def test_a_stall_of_the_bridge_process_with_frames_queued_is_not_a_sensor_timeout():
    """BridgeIO.read drains what has arrived before it judges a silence: 30 ms of the board's samples
    queued while the reader did not run come out as samples, not as a sensor timeout."""
    import can

    from ehs_hw_bridge.board_model import SteppedBoard
    from ehs_hw_bridge.bridge_io import BridgeIO
    channel = f"stall_{uuid.uuid4().hex[:8]}"
    board = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    io = BridgeIO(BridgeParams(safety=SafetyParams(sensor_timeout=0.02, command_timeout=5.0, rearm_ramp=0.0)),
                  CODEC, bus, 1e-3)
    fw = SteppedBoard(board)                               # the firmware's board (board_model)
    try:
        for k in range(3):
            fw.sample()
            assert io.read(time.monotonic() + 1.0) is not None
        io.activate()
        io.write(50.0, None)
        t_stall = time.monotonic()
        for k in range(3, 33):                             # the board goes on while the reader stalls
            fw.sample()
            time.sleep(0.001)
        while time.monotonic() - t_stall < 0.03:
            time.sleep(0.001)
        io.write(50.0, None)                               # the command watchdog is not what is tested
        got = [io.read(time.monotonic() + 1.0) for _ in range(30)]
        assert all(m is not None and m.p1_valid for m in got)
        assert io.core.state == ACTIVE, io.core.fault
    finally:
        io.close()
        board.shutdown()


# ------------------------------------------------------------------------------- the board's faults
@pytest.mark.parametrize("frames, what", [
    ((status(Fault=3, MotorPower=0), heartbeat(3)), "fault latched on the board (I2C error with the MD03"),
    ((status(Fault=4, MotorPower=0), heartbeat(3)), "fault latched on the board (MD03 current limit held"),
    ((status(Fault=5, MotorPower=0), heartbeat(3)), "fault latched on the board (MD03 over-temperature held"),
    ((status(EstopOpen=1, MotorPower=0),), "hardwired e-stop chain is open"),
])
def test_the_boards_own_faults_stop_the_pump(frames, what):
    core = running_core()
    out = []
    for f in frames:
        out += core.on_frame(*f, 0.010)[1]
    assert out and is_stop(out[0]) and what in core.fault, core.fault
    assert core.reset()
    with pytest.raises(RuntimeError, match=what.split(" (")[0]):   # still present: activation refused
        core.activate(0.011)


@pytest.mark.parametrize("bits", [{"CurrentLimit": 1}, {"OverTemperature": 1}, {"CurrentLimit": 1,
                                                                                 "OverTemperature": 1}])
def test_the_md03_limiter_flags_are_reported_not_tripped(bits):
    """The MD03's status bits are limiters (its 20-A current limit, its thermal limit): a normal start
    raises them for a moment.  The board latches when they hold (firmware: current_limit_trip_us,
    over_temperature_trip_us) and says so with State 3; one BoardStatus with a flag is no fault (on
    7ac98a3 it tripped the bridge at once)."""
    core = running_core()
    _m, frames = core.on_frame(*status(**bits), 0.010)
    assert not frames and core.state == ACTIVE
    assert core.limiters() and all("limit active" in x for x in core.limiters())


@pytest.mark.parametrize("frame", [status(), status(Busy=1), heartbeat(1), heartbeat(2)])
def test_a_healthy_board_report_is_no_fault(frame):
    core = running_core()
    _m, frames = core.on_frame(*frame, 0.010)
    assert not frames and core.state == ACTIVE


@pytest.mark.parametrize("board_timeout", [0.15, 0.35, 1.0])
def test_a_board_heartbeat_that_stops_stops_the_pump(board_timeout):
    core = running_core(board_timeout=board_timeout)
    core.on_frame(*heartbeat(1), 0.010)                    # arms the board watchdog
    t_stop = None
    for i in range(1, 3000):
        t = 0.010 + i * 1e-3
        core.on_frame(*enc(1000, 10 + i), t)
        core.on_frame(*pres(8.0, 6.0), t)
        core.command(50.0, t)
        if any(is_stop(f) for f in core.tick(t)):
            t_stop = t
            break
    assert t_stop is not None and board_timeout < t_stop - 0.010 <= board_timeout + 2e-3, t_stop
    assert "heartbeat" in core.fault


@pytest.mark.parametrize("board", [None, 0])
def test_a_board_that_has_not_heard_the_pc_is_not_driven_and_trips(board):
    """A board that sent no HeartbeatBoard, or says State 0 (init: it has not heard the PC's heartbeat),
    ignores drive commands: the bridge sends stop instead of believing it drives, and trips once the
    board stays so for board_timeout after activation (7ac98a3 drove a State-0 board)."""
    core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.0, board_timeout=0.05)), CODEC)
    if board is not None:
        core.on_frame(*heartbeat(board), 0.0)
    core.activate(0.0)
    t_trip = None
    for i in range(1, 200):
        t = i * 1e-3
        if board is not None and i % 10 == 0:
            core.on_frame(*heartbeat(board), t)            # a board in State 0 goes on saying so
        core.on_frame(*enc(1000, i), t)
        core.on_frame(*pres(8.0, 6.0), t)
        frame, _ = core.command(50.0, t)
        assert is_stop(frame), i
        if any(is_stop(f) for f in core.tick(t)) and t_trip is None:
            t_trip = t
    assert t_trip is not None and 0.0499 < t_trip - 1e-3 <= 0.052, t_trip      # from its first sample (1 ms)
    assert core.state == FAULT and "not ready" in core.fault and "does not hear" in core.fault


def test_a_board_that_sends_nothing_yet_is_no_fault():
    """Before the board's first frame (a lockstep emulator waiting for its readers, a board still
    booting) the bridge waits; the readiness watchdog arms with the first sample."""
    core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.0, board_timeout=0.05)), CODEC)
    core.activate(0.0)
    for i in range(1, 500):
        assert not any(is_stop(f) for f in core.tick(i * 1e-3))
    assert core.state == ACTIVE


def test_a_board_reboot_latches_and_the_bridge_will_not_drive_until_homed():
    """HeartbeatBoard.BootId changes: the board booted again (its counter restarted at 0, so the calibrated
    zero is lost).  Latched in any state; the reset clears the latch but the output stays disabled, with
    the reason, until the homing move has found the index; then the angle is the index's."""
    import dataclasses

    from ehs_hw_bridge.core import HOMING, HomingParams
    p = BridgeParams(safety=SafetyParams(rearm_ramp=0.0), homing=HomingParams(enabled=True, index_angle=0.3,
                                                                               speed=4.0, window=0.5))
    core = BridgeCore(p, CODEC)
    core.on_frame(*heartbeat(1, boot=0x1111), 0.0)
    core.activate(0.0)
    for k in range(5):
        core.on_frame(*enc(5000 + k, k), k * 1e-3)
        core.on_frame(*pres(8.0, 6.0), k * 1e-3)
        assert not is_stop(core.command(50.0, k * 1e-3)[0])
    _m, frames = core.on_frame(*heartbeat(0, boot=0x2222), 0.006)      # the board booted again
    assert frames and is_stop(frames[0]) and core.state == FAULT and "board rebooted" in core.fault
    assert "0x1111 -> 0x2222" in core.fault and not core.homed
    assert core.reset().startswith("board rebooted")
    with pytest.raises(RuntimeError, match="encoder not homed since board rebooted"):
        core.activate(0.007)
    assert any("~/home" in x for x in core.problems(0.007))
    core.on_frame(*heartbeat(1, boot=0x2222), 0.008)                   # it heard us: ok again
    core.on_frame(*enc(0, 0), 0.009)
    core.on_frame(*pres(8.0, 6.0), 0.009)
    core.start_homing(0.009)
    assert core.state == HOMING
    cmd = core.homing_step(0.010)
    _n, v = CODEC.decode(*cmd)
    assert v["Direction"] == 1 and v["Speed"] > 0                      # the slow homing move
    assert is_stop(core.command(50.0, 0.010)[0])                       # the controller's commands: stop
    core.on_frame(*CODEC.encode("EncoderIndex", {"Counts": 1234, "Edges": 1}), 0.011)
    core.on_frame(*enc(1240, 1), 0.011)
    core.on_frame(*pres(8.0, 6.0), 0.011)
    stop = core.homing_step(0.011)
    assert is_stop(stop) and core.homed and core.state == INACTIVE, core.homing_result
    assert core.zero == pytest.approx(0.3 - 1234 / core.cpr)
    m, _ = core.on_frame(*enc(1234, 2), 0.012), None
    core.on_frame(*pres(8.0, 6.0), 0.012)
    core.activate(0.013)                                               # homed: the output may be enabled
    assert core.state == ACTIVE
    m, _ = core.on_frame(*enc(1234, 3), 0.014)
    m, _ = core.on_frame(*pres(8.0, 6.0), 0.014)
    assert m.angle == pytest.approx(0.3)


def _pc_states(frames):
    out = []
    for arb, data in frames:
        name, v = CODEC.decode(arb, data)
        if name == "HeartbeatPC":
            out.append(int(v["State"]))
    return out


def test_a_board_that_says_it_has_not_heard_the_pc_since_its_boot_gets_the_pcs_idle_first():
    """The board takes a boot up only through the PC's idle (firmware: a PC still 'active' from before a
    reset would drive it with commands in flight).  At first contact the bridge answers HeartbeatBoard
    State 0 with State 1, then its own state, at once; a new boot id latches first and gets no idle."""
    core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.0)), CODEC)
    core.activate(0.0)                                                 # active before the board is heard
    _m, frames = core.on_frame(*heartbeat(0, boot=0x1111), 0.001)
    assert _pc_states(frames) == [1, 2], frames
    assert _pc_states(core.on_frame(*status(), 0.0015)[1]) == []      # its BoardStatus is no boot to answer
    _m, frames = core.on_frame(*heartbeat(1, boot=0x1111), 0.002)      # it heard us: nothing more to say
    assert _pc_states(frames) == []
    idle = BridgeCore(BridgeParams(), CODEC)                           # inactive: State 1 is its own state
    assert _pc_states(idle.on_frame(*heartbeat(0, boot=0x1111), 0.0)[1]) == [1]
    # a reboot: latched ("board rebooted", the stop), no idle - the board stays stopped until reset
    _m, frames = core.on_frame(*heartbeat(0, boot=0x2222), 0.003)
    assert core.state == FAULT and "board rebooted" in core.fault
    assert _pc_states(frames) == [] and frames and is_stop(frames[0])
    _m, frames = core.on_frame(*heartbeat(0, boot=0x2222), 0.004)      # still latched: still no idle
    assert _pc_states(frames) == []


def test_homing_that_finds_no_index_within_its_window_faults():
    from ehs_hw_bridge.core import HomingParams
    p = BridgeParams(safety=SafetyParams(rearm_ramp=0.0), homing=HomingParams(enabled=True, window=0.1,
                                                                               required_at_start=True))
    core = BridgeCore(p, CODEC)
    core.on_frame(*heartbeat(1), 0.0)
    core.on_frame(*enc(0, 0), 0.0)
    core.on_frame(*pres(8.0, 6.0), 0.0)
    with pytest.raises(RuntimeError, match="not homed since the bridge started"):
        core.activate(0.0)
    core.start_homing(0.001)
    k, out = 1, None
    while out is None or not is_stop(out):
        counts = int(k * 0.002 * core.cpr)                             # the move turns, no index
        core.on_frame(*enc(counts, k), k * 1e-3)
        core.on_frame(*pres(8.0, 6.0), k * 1e-3)
        out = core.homing_step(k * 1e-3)
        k += 1
    assert core.state == FAULT and "no index edge within 0.1 rad" in core.fault and not core.homed


# ---------------------------------------------------------------------------------- command mode
def test_a_command_of_another_mode_trips_instead_of_being_sent_as_rad_per_s():
    core = running_core()
    frame, _ = core.command(5.0, 0.010, pump_speed=False)   # 5 V of a valve controller
    assert is_stop(frame) and core.state == FAULT and "mode" in core.fault
    frame, _ = core.command(50.0, 0.011)
    assert is_stop(frame)


# ------------------------------------------------------------------------------------ re-arm ramp
@pytest.mark.parametrize("ramp", [0.2, 0.5, 2.0])
def test_after_a_reset_the_pump_ramps_instead_of_jumping(ramp):
    import dataclasses
    core = running_core()
    core.apply(dataclasses.replace(core.p, safety=dataclasses.replace(core.p.safety, rearm_ramp=ramp)))
    core.trip("e-stop service", 0.010)
    assert core.reset() == "e-stop service"
    t0 = 0.020
    core.on_frame(*enc(1000, 11), t0)
    core.on_frame(*pres(8.0, 6.0), t0)
    core.activate(t0)
    from ehs_hw_bridge.calibration import md03_command
    full = md03_command(core.full_speed(), core.p.md03)[1]           # what full speed is, for the check
    bytes_ = []
    for i in range(int(ramp / 1e-3) + 50):
        t = t0 + i * 1e-3
        b = speed_byte(core.command(2 * core.full_speed(), t)[0])  # the controller asks for more than full
        bytes_.append((t - t0, b))
    assert bytes_[0][1] == 0                                        # the first frame after the reset: stopped
    assert all(b2 >= b1 for (_, b1), (_, b2) in zip(bytes_, bytes_[1:]))
    for dt, b in bytes_:
        assert b <= math.ceil(full * dt / ramp) + 1, (dt, b, full)   # within the linear cap
    assert bytes_[-1][1] == full


def test_a_controller_that_starts_late_still_gets_the_ramp():
    """The ramp starts at the first command after activation, not at the activation: a controller
    that starts 2 s after the bridge is not let through at full speed at once (before, it was)."""
    core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.5)), CODEC)
    core.on_frame(*heartbeat(1), 0.0)
    core.activate(0.0)
    assert speed_byte(core.command(300.0, 2.0)[0]) == 0
    assert 0 < speed_byte(core.command(300.0, 2.1)[0]) < speed_byte(core.command(300.0, 2.6)[0])


def test_in_lockstep_the_ramp_and_the_heartbeat_follow_the_run_not_the_wall_clock():
    """Lockstep: the ramp runs on the run's clock (t_run = k dt) and a HeartbeatPC goes with the
    answer to every 100th sample, so a run that is slower or faster than real time ramps over the
    same samples and gives a board that judges the PC by the run's pace the same heartbeats."""
    def run(wall_per_sample):
        core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.5, command_timeout=5.0)), CODEC, 1e-3)
        core.on_frame(*heartbeat(1), 0.0)
        core.activate(0.0)
        out, hbs = [], []
        for k in range(700):
            t = k * wall_per_sample
            if core.sample_heartbeat(k, t) is not None:
                hbs.append(k)
            out.append(speed_byte(core.command(2 * core.full_speed(), t, k, t_run=k * 1e-3)[0]))
        return out, hbs
    slow, hb_slow = run(5e-3)
    fast, hb_fast = run(0.2e-3)
    assert slow == fast and hb_slow == hb_fast == list(range(0, 700, 100))
    assert slow[0] == 0 and slow[250] < slow[400] < slow[600] == slow[699]


def test_activation_itself_ramps_too():
    core = BridgeCore(BridgeParams(safety=SafetyParams(rearm_ramp=0.5)), CODEC)
    core.on_frame(*heartbeat(1), 0.0)
    core.activate(0.0)
    assert speed_byte(core.command(300.0, 0.0)[0]) == 0
    assert 0 < speed_byte(core.command(300.0, 0.1)[0]) < speed_byte(core.command(300.0, 0.6)[0])


# ================================================================================== node level
class Board:
    """The I/O board's end of a private virtual CAN bus: the firmware's board (ehs_hw_bridge.board_model,
    the project's one board model) on a rig held still, stepped one sample at a time by the test."""

    def __init__(self, channel):
        import can

        from ehs_hw_bridge.board_model import SteppedBoard
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.fw = SteppedBoard(self.bus)
        self.seen = 0

    def sample(self, angle=0.5, mA=(8.0, 6.0)):
        self.fw.rig.angle_rad = angle
        self.fw.hw.tx_override = list(mA)
        self.fw.sample()

    def motor_frames(self):
        self.fw.take()
        out = [f for f in self.fw.pc_frames[self.seen:] if f[0] == CODEC.id_of["MotorCommand"]]
        self.seen = len(self.fw.pc_frames)
        return out

    def close(self):
        self.bus.shutdown()


@pytest.fixture
def bridge(in_process, tmp_path):
    """``make(composed=True, **safety)`` -> (BridgeNode, Board), configured and active."""
    from conftest import load_doc, write_doc
    from ehs_hw_bridge.bridge_node import BridgeNode
    boards = []

    def make(composed=True, **safety):
        doc = load_doc("bench_ch6a_esmobc.yaml")
        channel = f"safety_{uuid.uuid4().hex[:8]}"
        sec = doc["ehs_bridge"]["ros__parameters"]
        sec["can"] = {"interface": "virtual", "channel": channel}
        sec.setdefault("safety", {}).update({"command_timeout": 5.0, "sensor_timeout": 5.0, **safety})
        f = write_doc(doc, tmp_path / f"bridge_{channel}.yaml")
        node = in_process(BridgeNode, f, composed=composed)
        board = Board(channel)
        boards.append(board)
        node.trigger_configure()
        node.trigger_activate()
        return node, board
    yield make
    for b in boards:
        b.close()


def _read(node, board, **kw):
    board.sample(**kw)
    return node.read(time.monotonic() + 2.0)


def _trigger(name):
    from std_srvs.srv import Trigger
    return getattr(Trigger, name)()


def _statuses(node):
    got = []
    pub = node.pub_status.publish
    node.pub_status.publish = lambda msg: (got.append((msg.state, msg.source, msg.fault)), pub(msg))
    return got


def test_the_lifecycle_leaves_active_while_the_bridge_is_faulted(bridge):
    from ehs_msgs.msg import ActuatorStatus
    from ehs_ros.rclpy_compat import lifecycle_state
    node, board = bridge()
    got = _statuses(node)
    for _ in range(3):
        assert _read(node, board) is not None
        node.write(50.0, None)
    node.supervise()
    assert lifecycle_state(node) == "active" and got[-1][0] == ActuatorStatus.ACTIVE
    node.on_estop(_trigger("Request"), _trigger("Response"))
    node.supervise()
    assert lifecycle_state(node) == "inactive"
    assert got[-1][0] == ActuatorStatus.FAULT and "e-stop" in got[-1][2]
    r = node.on_reset(_trigger("Request"), _trigger("Response"))
    assert r.success and r.message.startswith("cleared: e-stop service")
    node.supervise()
    assert lifecycle_state(node) == "active" and got[-1][0] == ActuatorStatus.ACTIVE


def test_a_broken_wire_stops_the_pump_and_a_reset_says_it_is_still_there(bridge):
    """... and the fault, the refused reset and the reset each go to /diagnostics at once (a bag holds
    them, not only the next 1-Hz summary)."""
    node, board = bridge()
    events = []
    pub = node.pub_diag.publish
    node.pub_diag.publish = lambda msg: (events.extend((st.hardware_id, st.message) for st in msg.status
                                                       if st.name.endswith("bridge event")), pub(msg))
    for _ in range(3):
        _read(node, board)
        node.write(50.0, None)
    board.motor_frames()
    m = _read(node, board, mA=(0.0, 6.0))                  # P1's wire breaks
    assert m is not None and not m.p1_valid
    assert node.io.core.state == FAULT and "P1" in node.io.core.fault
    frames = board.motor_frames()
    assert frames and all(is_stop(f) for f in frames)
    r = node.on_reset(_trigger("Request"), _trigger("Response"))
    assert not r.success and r.message.startswith("refused: 'pressure transmitter P1"), r.message
    assert "its cause is still present: pressure transmitter P1: 0.00 mA" in r.message, r.message
    assert node.io.core.state == FAULT and "P1" in node.io.core.fault     # the fault stays latched
    node.write(50.0, None)
    assert all(is_stop(f) for f in board.motor_frames())    # the output stays stopped
    _read(node, board)                                       # the wire is mended
    r = node.on_reset(_trigger("Request"), _trigger("Response"))
    assert r.success and r.message.startswith("cleared: pressure transmitter P1"), r.message
    assert [w for w, _m in events] == ["fault", "reset refused", "reset"], events
    assert "pressure transmitter P1" in events[0][1] and events[1][1].startswith("refused:"), events


def test_a_valve_voltage_on_the_pump_bridge_trips_at_node_level(bridge):
    from ehs_msgs.msg import ActuatorCommand
    node, board = bridge(composed=False)
    _read_standalone = board.sample
    _read_standalone()
    from rclpy.serialization import serialize_message
    msg = ActuatorCommand()
    msg.mode, msg.value = ActuatorCommand.MODE_VALVE_VOLTAGE, 5.0
    node.on_command(serialize_message(msg))                  # the command subscription is raw
    assert node.io.core.state == FAULT and "mode" in node.io.core.fault
    msg.mode, msg.value = ActuatorCommand.MODE_PUMP_SPEED, 50.0
    node.on_command(serialize_message(msg))
    frames = board.motor_frames()
    assert frames and all(is_stop(f) for f in frames)


def test_a_second_command_publisher_stops_the_pump_and_names_both_nodes(bridge):
    import rclpy

    from conftest import wait_for
    from ehs_msgs.msg import ActuatorCommand
    from ehs_ros import topics
    node, board = bridge(composed=False)
    a = rclpy.create_node("controller_a", context=node.context)
    pa = a.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP)
    node.supervise()
    assert node.io.core.state == ACTIVE                     # one controller: fine
    b = rclpy.create_node("controller_b", context=node.context)
    pb = b.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP)
    try:
        assert wait_for(lambda: len(node.get_publishers_info_by_topic(topics.COMMAND)) >= 2)
        node.supervise()
        assert node.io.core.state == FAULT
        assert "controller_a" in node.io.core.fault and "controller_b" in node.io.core.fault
        assert all(is_stop(f) for f in board.motor_frames()[-1:])
    finally:
        a.destroy_publisher(pa)
        b.destroy_publisher(pb)
        a.destroy_node()
        b.destroy_node()


def test_a_reset_that_races_the_supervision_leaves_the_bridge_active(bridge):
    """~/reset (an operator's service call) and the 50-Hz supervision run on different threads.  The
    supervision saw the latched fault, then waited for the lock while the reset cleared it and
    re-enabled the output; it must not then deactivate the bridge on what it saw before (it did: the
    bridge stayed inactive, and every later reset said 'no latched fault' - seen in CI)."""
    import threading

    from ehs_ros.rclpy_compat import lifecycle_state
    node, board = bridge()
    for _ in range(3):
        _read(node, board)
        node.write(50.0, None)
    node.on_estop(_trigger("Request"), _trigger("Response"))
    assert node.io.core.state == FAULT and lifecycle_state(node) == "active"

    class Probe:                      # the node's transition lock, telling when someone waits for it
        def __init__(self, lock):
            self.lock, self.waiting = lock, threading.Event()

        def __enter__(self):
            if threading.current_thread() is not main:
                self.waiting.set()
            self.lock.acquire()
            return self

        def __exit__(self, *exc):
            self.lock.release()
    main = threading.current_thread()
    probe = node._transition = Probe(node._transition)
    probe.lock.acquire()                                   # as a reset in progress holds it
    sup = threading.Thread(target=node.supervise)
    sup.start()
    assert probe.waiting.wait(10.0)                        # the supervision waits for the lock
    node.on_reset(_trigger("Request"), _trigger("Response"))   # the reset clears the fault, re-arms
    probe.lock.release()
    sup.join(10.0)
    assert node.io.core.state == ACTIVE and lifecycle_state(node) == "active", (node.io.core.state,
                                                                               lifecycle_state(node))


def test_a_reset_at_node_level_does_not_step_the_pump_to_full_speed(bridge):
    node, board = bridge(rearm_ramp=2.0)
    for _ in range(3):
        _read(node, board)
        node.write(300.0, None)
    node.on_estop(_trigger("Request"), _trigger("Response"))
    node.supervise()
    board.motor_frames()
    node.on_reset(_trigger("Request"), _trigger("Response"))
    _read(node, board)
    node.write(300.0, None)                                 # the controller still asks for full speed
    first = board.motor_frames()[-1]
    full = speed_byte(node.io.core.command(node.io.core.full_speed(), time.monotonic() + 10.0)[0])
    assert speed_byte(first) < 0.5 * full, (speed_byte(first), full)


# ------------------------------------------------------------------------- the controller hears it
@pytest.mark.parametrize("scenario", ["ch6a_pid.yaml", "ch6a_esmobc.yaml"])
def test_the_controller_freezes_while_the_actuator_is_stopped(in_process, tmp_path, scenario):
    """Integrators and observers hold their states; the output is the safe value; afterwards control
    resumes from the frozen states (not from a wound-up integral)."""
    from conftest import scenario_copy
    from ehs_controllers.controller_node import ControllerNode
    from ehs_core.signals import Measurement
    from ehs_msgs.msg import ActuatorStatus
    from ehs_ros import convert
    node = in_process(ControllerNode, scenario_copy(tmp_path, scenario))
    cmds = []
    pub = node.pub_cmd.publish
    from ehs_ros.wire import CommandWire, SensorWire

    def seen(raw):                                           # the node publishes CDR bytes (ehs_ros.wire)
        _k, _t, _mode, value, _sat, safe, reason = CommandWire.decode(raw)
        cmds.append((value, safe, reason))
        pub(raw)
    node.pub_cmd.publish = seen

    def feed(k):                                             # the actuator does not move: a growing error
        node.on_sensor(SensorWire().encode(Measurement(k=k, t=k * 1e-3, angle=0.0, p1=4.0e6, p2=3.0e6), k * 1e-3))

    def frozen():
        c = node.stack.controller
        return (getattr(c, "integral", None), repr(getattr(node.stack.observers[0], "z", None)))
    for k in range(50):
        feed(k)
    before = frozen()
    import copy
    twin = copy.deepcopy(node.stack)                      # the stack as it was stopped
    st = ActuatorStatus()
    st.state, st.source, st.fault = ActuatorStatus.FAULT, "bridge", "e-stop service"
    node.on_actuator_status(st)
    for k in range(50, 3000):
        feed(k)
    assert frozen() == before
    assert all(safe and u == node.stack.safe_value and "actuator stopped" in why for u, safe, why in cmds[50:])
    st.state, st.fault = ActuatorStatus.ACTIVE, ""
    node.on_actuator_status(st)
    feed(3000)
    u, safe, _ = cmds[-1]
    assert not safe
    # control resumes from the states frozen at the stop, the first interval counted as one period
    twin.hold("bridge: e-stop service")
    twin.release()
    expect = twin.step(Measurement(k=3000, t=3.0, angle=0.0, p1=4.0e6, p2=3.0e6)).command
    assert u == expect.u and frozen()[0] == getattr(twin.controller, "integral", None)


def test_the_real_time_sim_plant_stops_like_the_bridge_when_commands_stop(in_process, tmp_path):
    """The sim plant's command watchdog: the same timeout, the same safe input (0), latched until ~/reset,
    and on ehs/actuator_status."""
    import threading

    from conftest import scenario_copy, wait_for
    from rclpy.serialization import serialize_message

    from ehs_hw_bridge.core import SafetyParams as BridgeSafety
    from ehs_msgs.msg import ActuatorCommand, ActuatorStatus
    from ehs_plant_sim.plant_node import PlantNode

    def edit(doc):
        doc["/**"]["ros__parameters"]["run"].update(mode="realtime", duration=30.0, window_t0=1.0, window_t1=30.0)
    node = in_process(PlantNode, scenario_copy(tmp_path, "ch6a_esmobc.yaml", edit=edit))
    assert node.ls.command_timeout == BridgeSafety().command_timeout       # the same reflex as the bench
    got = _statuses(node)
    applied = []
    advance = node.sim.advance
    node.sim.advance = lambda u: (applied.append(u), advance(u))
    th = threading.Thread(target=node.realtime_loop, daemon=True)
    th.start()
    try:
        msg = ActuatorCommand()
        msg.mode, msg.value = ActuatorCommand.MODE_PUMP_SPEED, 100.0
        for k in range(30):
            msg.sample = node.sim.k
            node.on_command(serialize_message(msg))          # the plant's command subscription is raw
            time.sleep(0.002)
        assert wait_for(lambda: node.latched, timeout=20.0)
        assert "command watchdog" in node.latched
        assert got and got[-1][0] == ActuatorStatus.FAULT and got[-1][1] == "sim"
        n = len(applied)
        assert wait_for(lambda: len(applied) > n + 20, timeout=20.0)
        assert set(applied[n:]) == {0.0}
        node.on_command(serialize_message(msg))               # a late command does not re-arm it
        n = len(applied)
        assert wait_for(lambda: len(applied) > n + 20, timeout=20.0) and set(applied[n + 2:]) == {0.0}
        r = node.on_reset(_trigger("Request"), _trigger("Response"))
        assert r.message.startswith("cleared: command watchdog") and not node.latched
        assert got[-1][0] == ActuatorStatus.ACTIVE
    finally:
        node.done = True
        th.join(timeout=10.0)


# ---------------------------------------------------------------------- latches logged when they happen
def test_every_latch_is_logged_when_it_happens(bridge, in_process, tmp_path, capfd):
    """The bridge's core-detected fault, the controller's guard latch and the sim plant's watchdog are in
    the log at once - not only in a reset reply or the final summary."""
    import dataclasses

    from conftest import scenario_copy
    from ehs_controllers.controller_node import ControllerNode
    from ehs_core.signals import Measurement
    from ehs_ros import convert
    node, board = bridge()
    _read(node, board)
    _read(node, board, mA=(25.0, 6.0))                     # a short: the transmitter's current too high
    c = in_process(ControllerNode, scenario_copy(tmp_path, "ch6a_esmobc.yaml"))
    good = Measurement(k=0, t=0.0, angle=0.1, p1=4.0e6, p2=3.0e6)
    from rclpy.serialization import serialize_message
    c.on_sensor(serialize_message(convert.sensor_msg(good)))
    c.on_sensor(serialize_message(convert.sensor_msg(dataclasses.replace(good, k=1, t=1e-3, angle=math.nan))))
    text = ""

    def logged():                                          # rcutils writes stderr itself
        nonlocal text
        text += capfd.readouterr().err
        return "motor stopped: pressure transmitter P1" in text and "latched: sample 1" in text
    from conftest import wait_for
    wait_for(logged, timeout=20.0, step=0.05)
    assert "motor stopped: pressure transmitter P1" in text, text[-2000:]
    assert "latched: sample 1" in text, text[-2000:]
