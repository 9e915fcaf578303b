"""The real-time loop core (ehs_runtime.rt, ehs_runtime.timing): loop-timing statistics, the loop
on the sim plant and on the bridge's bus side, without ROS (behaviour, not speed: the figures are
./ehs bench's job)."""
import math
import time

import pytest

from ehs_runtime.timing import LoopStats, TimingThresholds, percentile


def test_percentiles_by_nearest_rank():
    v = list(range(1, 101))
    assert percentile(v, 50) == 50 and percentile(v, 99) == 99 and percentile(v, 100) == 100
    assert math.isnan(percentile([], 50))


def test_misses_levels_and_the_consecutive_miss_trip():
    st = LoopStats(1e-3, TimingThresholds(max_consecutive_misses=3, miss_warn_pct=1.0, miss_error_pct=5.0))
    for _ in range(97):
        assert not st.tick(50e-6, {"read": 10e-6, "estimate_control": 30e-6, "write": 20e-6}, 100e-6)
    assert st.tick(1.5e-3, {}, 0.0)                 # woke more than a period late
    assert st.tick(10e-6, {}, 2.5e-3)               # its work overran two periods
    assert not st.tripped and st.consecutive == 2
    assert st.tick(1.2e-3, {}, 0.0) and st.tripped
    w = st.window()
    assert w["ticks"] == 100 and w["missed"] == 3 and w["missed_pct"] == pytest.approx(3.0)
    assert w["level"] == "error"                    # tripped
    assert w["latency_p50_us"] == pytest.approx(60.0)
    assert st.window()["ticks"] == 0                # the window restarts


def test_composed_loop_runs_at_the_period_and_trips_on_consecutive_misses(tmp_path, monkeypatch):
    from conftest import short_scenario
    from ehs_runtime import rt
    from ehs_runtime.rt import RtLoop, RtParams
    from ehs_runtime.scenario import load_scenario
    scn = load_scenario(short_scenario(tmp_path, duration=0.3, name="ch4_slow_desmo_bc.yaml"))
    deadlines, wakes = [], []

    class Recording(rt.Sleeper):
        def until(self, deadline_ns):
            deadlines.append(deadline_ns)
            return super().until(deadline_ns)
    monkeypatch.setattr(rt, "Sleeper", Recording)
    loop = RtLoop.offline(scn.plant, scn.controller, RtParams())
    read = loop.io.read
    loop.io.read = lambda t: (wakes.append(t), read(t))[1]
    res = loop.run()
    assert res["ticks"] == 301 and loop.io.plant.k == 300        # samples 0..300, as run_offline
    # at the period: tick k sleeps to the absolute deadline start + k dt (no drift, however late a tick
    # was) and never reads before it (how late it woke is the VM's, and ./ehs bench's business); a stall
    # of this VM skips deadlines (overrun: skip), whose samples are read without a sleep of their own
    period = int(round(scn.plant.run.dt * 1e9))
    offsets = [d - deadlines[0] for d in deadlines]
    assert all(o % period == 0 for o in offsets) and offsets == sorted(set(offsets))
    assert len(deadlines) + res["overrun_skipped"] == 301 and res["samples"] == len(deadlines)
    assert len(wakes) == 301 and all(w >= deadlines[0] * 1e-9 - 1e-6 for w in wakes)
    # a latch here must be a trip explained by the misses it counted (every latch text says "consecutive", so
    # checking the text proved nothing; issue 31): misses in a row, or the miss rate (CI: a stall of the VM
    # missed 68 of 200 ticks, 9 in a row at most - the rate trip, 34 % against its 30 %)
    th = RtParams().thresholds
    assert not res["latched"] or res["max_consecutive_missed"] >= th.max_consecutive_misses \
        or res["max_miss_rate_pct"] >= th.miss_rate_trip_pct, res
    # a controller that takes 3 ms per step (on a clock the test moves: exact, whatever this VM's stalls):
    # misses in a row -> the output is held at its safe value
    clock = _VirtualTime(monkeypatch)
    slow = RtLoop.offline(scn.plant, scn.controller, RtParams(thresholds=TimingThresholds(max_consecutive_misses=5)))
    step = slow.control
    sent = []

    def slow_step(m):
        clock.spend(3e-3)
        return step(m)
    slow.control = slow_step
    real_advance = slow.io.plant.advance
    slow.io.plant.advance = lambda u: (sent.append(u), real_advance(u))
    slow.n = 40
    tripped_at = []
    slow.on_trip = lambda reason: tripped_at.append(len(sent))       # samples integrated before the latch
    res = slow.run()
    assert "consecutive missed ticks" in res["latched"] and res["max_consecutive_missed"] >= 5
    # from the tripping miss on, only the safe value (a skipped sample's too: the sample whose passing
    # made the count is written safe)
    assert len(tripped_at) == 1 and tripped_at[0] <= 6, (tripped_at, sent)
    assert all(u == 0.0 for u in sent[tripped_at[0]:]), sent


class _VirtualTime:
    """A monotonic clock that only the test moves: the sleeper sets it to the deadline, the work adds its
    cost.  The loop's overrun handling on it is exact, whatever this VM's own stalls."""

    def __init__(self, monkeypatch):
        import types

        from ehs_runtime import rt
        self.ns = 10 ** 12
        clock = self

        class Sleeper:
            def until(self, deadline_ns):
                clock.ns = max(clock.ns, deadline_ns)
        monkeypatch.setattr(rt, "Sleeper", Sleeper)
        monkeypatch.setattr(rt, "time", types.SimpleNamespace(
            monotonic=lambda: self.ns * 1e-9, monotonic_ns=lambda: self.ns, thread_time=time.thread_time,
            time=time.time, sleep=lambda s: None))

    def spend(self, seconds: float) -> None:
        self.ns += int(round(seconds * 1e9))


@pytest.mark.parametrize("overrun,costly_skip", [("skip", False), ("skip", True), ("replay", False)])
def test_a_stall_skips_to_the_current_deadline_holding_the_command(tmp_path, monkeypatch, overrun, costly_skip):
    """Issue 36 item 5: a 6-ms stall with 0.6-ms ticks.  Replayed, every passed tick runs back to back at
    its full cost, the backlog drains at 0.4 ms a tick and the 6 ms become 15 missed ticks in a row: the
    loop latches where the bare loop (cheap ticks) counts 6.  Skipped, the samples that passed go by with
    the command held - read, integrated, recorded as held - and the loop counts what the stall was."""
    from conftest import short_scenario
    from ehs_runtime.rt import RtLoop, RtParams
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.stack import ControlStack
    clock = _VirtualTime(monkeypatch)
    scn = load_scenario(short_scenario(tmp_path, duration=0.3, name="ch6a_esmobc.yaml"))
    loop = RtLoop.offline(scn.plant, scn.controller, RtParams(overrun=overrun, telemetry="ring"))
    step, records, sent, held_now = loop.control, [], [], [False]

    def costly(m):
        clock.spend(0.6e-3 + (6e-3 if m.k == 100 else 0.0))
        return step(m)
    loop.control = costly
    loop.publish = lambda m, out, u: records.append((m.k, m.t, out.command.reason, u))
    advance = loop.io.plant.advance
    loop.io.plant.advance = lambda u: (sent.append(u), advance(u))
    if overrun == "skip" and costly_skip:
        # a skipped sample costs work too (read, integrate, record): 0.3 ms here.  Timed from the wake, that
        # work made the tick after a skip overrun - a miss of its own - and the next wake skip again
        read = loop.io.read
        loop.io.read = lambda t: (clock.spend(0.3e-3) if held_now[0] else None, read(t))[1]
        skip_ = loop._skip
        loop._skip = lambda *a: (held_now.__setitem__(0, True), skip_(*a), held_now.__setitem__(0, False))
    res = loop.run()
    assert loop.io.plant.k == loop.n == 300 and len(sent) == 300
    assert [r[0] for r in records] == list(range(301))           # every sample recorded, skipped or not
    if overrun == "replay":
        assert res["max_consecutive_missed"] >= 10 and "consecutive missed ticks" in res["latched"]
        assert res["overrun_skipped"] == 0
        return
    if costly_skip:
        # tick 100 ends at 106.6 ms; 101-105 skipped by 108.1 ms, when 106 and 107 have passed too: skipped
        # (by 108.7); tick 108 wakes 0.7 ms late and is on time.  1 + 5 + 2 in a row, as a bare loop counts
        assert not res["latched"] and res["max_consecutive_missed"] == 8 and res["overrun_skipped"] == 7
        assert res["overrun_skips"] == 2 and [r[0] for r in records if r[2] == ControlStack.HELD] == list(range(101, 108))
        return
    assert not res["latched"] and res["max_consecutive_missed"] == 6      # tick 100's overrun + 5 skipped
    assert res["overrun_skipped"] == 5 and res["overrun_skips"] == 1 and res["samples"] == 296
    assert res["jitter_max_us"] == pytest.approx(5600.0, rel=0.02)       # the stall, as the bare loop sees it
    held = [r for r in records if r[2] == ControlStack.HELD]
    assert [r[0] for r in held] == [101, 102, 103, 104, 105]
    assert all(r[3] == records[100][3] for r in held) and sent[101:106] == [records[100][3]] * 5
    # the controller's next sample is 106, with the 6-ms interval its observers integrate over
    assert records[106][2] != ControlStack.HELD and records[106][1] - records[100][1] == pytest.approx(6e-3)


# ------------------------------------------------------------------ the composed loop on the bridge
def _bridge_loop(tmp_path, seconds, with_board=True, start_timeout=2.0):
    """RtLoop on BridgeIO over a private virtual CAN channel; the emulator in a thread (real
    time) and a sniffer bus that sees every frame the PC sends."""
    import threading
    import uuid

    import can

    from ehs_hw_bridge.bridge_config import bridge_config
    from ehs_hw_bridge.bridge_io import BridgeIO
    from ehs_hw_bridge.emulator import start_emulator
    from ehs_hw_bridge.protocol import Codec
    from ehs_runtime.rt import RtLoop, RtParams
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.stack import ControlStack
    from conftest import load_doc
    doc = load_doc("hw_emulated_ch6a_esmobc.yaml")
    scn_file = tmp_path / "hw.yaml"
    import yaml
    scn_file.write_text(yaml.safe_dump(doc))
    scn = load_scenario(str(scn_file))
    br = dict(doc["ehs_bridge"]["ros__parameters"])
    br["safety"] = {**br["safety"], "command_timeout": 0.02, "sensor_timeout": 0.02}
    br["run"] = doc["/**"]["ros__parameters"]["run"]
    bcfg = bridge_config(br)
    channel = f"rt_{uuid.uuid4().hex[:8]}"
    codec = Codec(bcfg.can)
    sniffer = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    io = BridgeIO(bcfg.bridge, codec, bus, 1e-3)
    emu = None
    if with_board:
        stop = threading.Event()
        th, core = start_emulator(scn.plant, codec, bcfg.bridge.md03, bcfg.bridge.transmitter, channel,
                                  int(seconds * 1e3) + 1000, 1e-3, False, stop)
        emu = (th, stop, core)
    io.activate()
    n = int(round(seconds / 1e-3))
    loop = RtLoop(io, ControlStack(scn.controller).step, RtParams(seconds=seconds, start_timeout=start_timeout),
                  1e-3, n, scn.controller.output.safe_value)
    return loop, io, emu, sniffer, codec


def _sent(sniffer, codec):
    out = []
    while (m := sniffer.recv(timeout=0.0)) is not None:
        name, v = codec.decode(m.arbitration_id, bytes(m.data))
        out.append((name, v))
    return out


def _is_stop(v):
    return v["Speed"] == 0 and v["Direction"] == 0


def test_composed_loop_on_the_bridge_follows_the_boards_samples_and_ends_stopped(tmp_path):
    loop, io, (th, stop, core), sniffer, codec = _bridge_loop(tmp_path, 0.5)
    from conftest import wait_for
    try:
        res = loop.run()
    finally:
        io.close()
        # the emulated board takes the close()'s stop frames before it is stopped (not a fixed wait)
        wait_for(lambda: core.hw.md03_demand() == 0.0, timeout=10)
        stop.set()
        th.join(timeout=2.0)
    frames = _sent(sniffer, codec)
    cmds = [v for n, v in frames if n == "MotorCommand"]
    assert res["ticks"] == 501 and not res["error"]
    # one command per sample the loop answered (lost ticks send none), all through the MD03 mapping
    assert len(cmds) >= 0.9 * res["ticks"] - res["missed"]
    assert any(not _is_stop(v) for v in cmds)                 # the controller drove the pump
    assert all(_is_stop(v) for v in cmds[-3:])                # close(): stop, three times
    assert core.hw.md03_demand() == 0.0                        # the emulated MD03 did stop
    assert any(n == "HeartbeatPC" for n, _ in frames)
    assert res["loop_thread_cpu_pct"] > 0.0 and math.isfinite(res["latency_p50_us"])


def test_composed_loop_on_the_bridge_without_a_board_is_an_error_and_stops(tmp_path):
    loop, io, _, sniffer, codec = _bridge_loop(tmp_path, 0.5, with_board=False, start_timeout=0.2)
    res = loop.run()
    io.close()
    cmds = [v for n, v in _sent(sniffer, codec) if n == "MotorCommand"]
    assert "no sample from the board within 0.2 s" in res["error"] and res["ticks"] == 0
    assert cmds and all(_is_stop(v) for v in cmds)


def test_composed_loop_on_the_bridge_goes_safe_when_the_board_falls_silent(tmp_path):
    import threading

    from ehs_hw_bridge.core import FAULT
    loop, io, (th, stop, core), sniffer, codec = _bridge_loop(tmp_path, 0.6)
    threading.Timer(0.25, stop.set).start()                  # the board stops sending
    try:
        res = loop.run()
    finally:
        io.close()
    cmds = [v for n, v in _sent(sniffer, codec) if n == "MotorCommand"]
    assert "consecutive missed ticks" in res["latched"]
    assert io.core.state == FAULT and "sensor timeout" in io.core.fault
    assert res["missed"] >= 300 and res["ticks"] == 601     # the loop keeps its schedule without samples
    assert _is_stop(cmds[-1]) and sum(_is_stop(v) for v in cmds) >= 4


def test_streaming_percentiles_are_within_one_percent_and_never_below():
    import random
    from ehs_runtime.timing import StreamingQuantiles
    rnd = random.Random(7)
    v = [rnd.lognormvariate(math.log(50e-6), 0.8) for _ in range(20_000)] + [0.0, 3e-3, 0.25]
    q = StreamingQuantiles()
    for x in v:
        q.add(x)
    assert len(q) == len(v) and q.maximum == max(v)
    for p in (1, 50, 90, 99, 99.9, 100):
        exact = percentile(v, p)
        assert exact <= q.percentile(p) <= exact * 1.01 + 1e-7, (p, exact, q.percentile(p))
    assert math.isnan(StreamingQuantiles().percentile(50)) and math.isnan(StreamingQuantiles().maximum)


def test_loop_statistics_memory_does_not_grow_with_the_run():
    """An endurance run: 300,000 ticks (5 min at 1 kHz) add almost nothing once the window restarts
    every second; per-tick lists for the totals would take tens of MB."""
    import tracemalloc
    st = LoopStats(1e-3)
    stages = {"read": 10e-6, "estimate_control": 30e-6, "write": 20e-6, "telemetry": 5e-6}
    for _ in range(5000):                       # warm up: the window lists, the histograms' bins
        st.tick(50e-6, stages, 100e-6)
    st.window()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    for k in range(300_000):
        st.tick(40e-6 + 1e-9 * (k % 997), stages, 100e-6)
        if k % 1000 == 999:
            st.window()
    grown = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert grown < 1_000_000, grown
    tot = st.totals()
    assert tot["ticks"] == 305_000 and 40.0 <= tot["jitter_p50_us"] <= 41.0 * 1.01


def _pm_qos_now(path="/dev/cpu_dma_latency") -> int:
    """The kernel's current CPU wake-up latency target [us] (reading the device gives it)."""
    with open(path, "rb") as f:
        return int.from_bytes(f.read(4), "little", signed=True)


def test_the_cpu_latency_request_holds_while_open_and_ends_with_it():
    import os

    from ehs_runtime.rt import CpuLatencyRequest
    path = CpuLatencyRequest.PATH
    if not (os.path.exists(path) and os.access(path, os.R_OK | os.W_OK)):
        pytest.skip(f"{path} is not writable here (needs root or a udev rule)")
    before = _pm_qos_now()
    if before == 0:
        pytest.skip("another process holds a 0-us request already: nothing to observe")
    with CpuLatencyRequest(0) as pm:
        assert pm.held and not pm.warning
        assert _pm_qos_now() == 0
    assert not pm.held and _pm_qos_now() == before
    with CpuLatencyRequest(-1) as pm:                  # -1: leave the system's setting
        assert not pm.held and _pm_qos_now() == before


def test_a_cpu_latency_request_that_cannot_be_made_warns_and_the_loop_goes_on(tmp_path):
    from ehs_runtime.rt import CpuLatencyRequest
    with CpuLatencyRequest(0, path=str(tmp_path / "no_such_device")) as pm:
        assert not pm.held
        assert "cpu_dma_latency 0 us not applied" in pm.warning and "No such file" in pm.warning


def test_a_starved_loop_trips_on_its_miss_rate_though_no_run_reaches_the_consecutive_limit(tmp_path, monkeypatch):
    """Issue 31's soak: a loop starved by a busy machine missed ticks in runs of 3-24 (no 10 in a row for
    seconds), its held commands drove the valve plant past the supply pressure and the controller's output
    went NaN 4 s later.  Every third tick costing 2.5 ms here: runs of one or two misses, far from 10 in a
    row - the miss rate (30 % of the last 200 ticks) trips, and from then on only the safe value."""
    from conftest import short_scenario
    from ehs_runtime.rt import RtLoop, RtParams
    from ehs_runtime.scenario import load_scenario
    clock = _VirtualTime(monkeypatch)
    scn = load_scenario(short_scenario(tmp_path, duration=1.0, name="ch4_slow_desmo_bc.yaml"))
    loop = RtLoop.offline(scn.plant, scn.controller, RtParams())
    step, sent, tripped_at = loop.control, [], []

    def starved(m):
        clock.spend(2.5e-3 if m.k % 3 == 0 and m.k >= 100 else 0.2e-3)
        return step(m)
    loop.control = starved
    real_advance = loop.io.plant.advance
    loop.io.plant.advance = lambda u: (sent.append(u), real_advance(u))
    loop.on_trip = lambda reason: tripped_at.append(len(sent))
    res = loop.run()
    assert res["max_consecutive_missed"] < 10, res["max_consecutive_missed"]
    assert "of the last 200 ticks missed" in res["latched"] and "limit 30 %" in res["latched"], res["latched"]
    assert res["max_miss_rate_pct"] >= 30.0
    # not before the window is full (200 ticks), and within it once the starving began at sample 100
    assert len(tripped_at) == 1 and 199 <= tripped_at[0] <= 100 + 200, tripped_at
    assert all(u == 0.0 for u in sent[tripped_at[0]:]), sent[tripped_at[0]:][:10]
    # the same loop with the rate trip off (0) does not latch
    clock2 = _VirtualTime(monkeypatch)
    from ehs_runtime.timing import TimingThresholds
    loop2 = RtLoop.offline(scn.plant, scn.controller, RtParams(thresholds=TimingThresholds(miss_rate_trip_pct=0.0)))
    step2 = loop2.control
    loop2.control = lambda m: (clock2.spend(2.5e-3 if m.k % 3 == 0 and m.k >= 100 else 0.2e-3), step2(m))[1]
    assert not loop2.run()["latched"]
