"""Issue 7: loop-timing statistics and the composed real-time loop (behaviour, not speed:
the figures are ./ehs bench's job)."""
import math
import time

import pytest

from ehs_core.timing import LoopStats, TimingThresholds, percentile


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


def test_composed_loop_runs_at_the_period_and_trips_on_consecutive_misses(tmp_path):
    from conftest import short_scenario
    from ehs_bringup.rt_loop import RtLoop, RtParams
    from ehs_core.config import load_scenario
    scn = load_scenario(short_scenario(tmp_path, duration=0.3, name="ch4_slow_desmo_bc.yaml"))
    loop = RtLoop(scn.plant, scn.controller, RtParams())
    res = loop.run()
    assert res["ticks"] == 301 and res["seconds"] == pytest.approx(0.3, abs=0.1)
    assert not res["latched"] or "consecutive" in res["latched"]
    # a controller that takes 3 ms per step: misses in a row -> the output is held at its safe value
    slow = RtLoop(scn.plant, scn.controller, RtParams(thresholds=TimingThresholds(max_consecutive_misses=5)))
    step = slow.stack.step
    sent = []

    def slow_step(m, age=None):
        time.sleep(3e-3)
        return step(m, age)
    slow.stack.step = slow_step
    real_advance = slow.plant.advance
    slow.plant.advance = lambda u: (sent.append(u), real_advance(u))
    slow.n = 40
    res = slow.run()
    assert "consecutive missed ticks" in res["latched"] and res["max_consecutive_missed"] >= 5
    assert sent[-1] == 0.0 and all(u == 0.0 for u in sent[6:])


# ------------------------------------------------------------------ the composed loop on the bridge
def _bridge_loop(tmp_path, seconds, start_emulator=True, start_timeout=2.0):
    """RtLoop on BridgeIO over a private virtual CAN channel; the emulator in a thread (real
    time) and a sniffer bus that sees every frame the PC sends."""
    import uuid

    import can

    from ehs_bringup.rt_loop import RtLoop, RtParams
    from ehs_core.config import load_scenario
    from ehs_hw_bridge.config import bridge_config
    from ehs_hw_bridge.protocol import Codec
    from ehs_hw_bridge.rt_io import BridgeIO, start_emulator as start_emu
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
    if start_emulator:
        _th, stop, core = start_emu(scn.plant, codec, bcfg.bridge.md03, bcfg.bridge.transmitter, channel,
                                    int(seconds * 1e3) + 1000, 1e-3)
        emu = (_th, stop, core)
    io.activate()
    loop = RtLoop(None, scn.controller, RtParams(seconds=seconds, start_timeout=start_timeout), io=io)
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
    try:
        res = loop.run()
    finally:
        io.close()
        time.sleep(0.02)
        stop.set()
        th.join(timeout=2.0)
    frames = _sent(sniffer, codec)
    cmds = [v for n, v in frames if n == "MotorCommand"]
    assert res["ticks"] == 501 and not res["error"]
    # one command per sample the loop answered (lost ticks send none), all through the MD03 mapping
    assert len(cmds) >= 0.9 * res["ticks"] - res["missed"]
    assert any(not _is_stop(v) for v in cmds)                 # the controller drove the pump
    assert all(_is_stop(v) for v in cmds[-3:])                # close(): stop, three times
    assert core.u == 0.0                                       # the emulated motor did stop
    assert any(n == "HeartbeatPC" for n, _ in frames)
    assert res["loop_thread_cpu_pct"] > 0.0 and math.isfinite(res["latency_p50_us"])


def test_composed_loop_on_the_bridge_without_a_board_is_an_error_and_stops(tmp_path):
    loop, io, _, sniffer, codec = _bridge_loop(tmp_path, 0.5, start_emulator=False, start_timeout=0.2)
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


# ------------------------------------------------------------------ the executables, as a user runs them
def _rt_loop(*args, timeout=60):
    import subprocess

    from conftest import executable
    return subprocess.run([executable("ehs_bringup", "rt_loop"), "--ros-args", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_rt_loop_on_the_bridge_and_emulator_runs_and_exits_cleanly():
    from ehs_core.config import find_config
    r = _rt_loop("--params-file", str(find_config("scenarios/hw_emulated_rt_ch6a_esmobc.yaml")),
                 "-p", "ehs_rt:seconds:=0.5")
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "bench emulator on the virtual bus" in out and "loop done: ticks 501" in out


@pytest.mark.parametrize("override, message", [
    ("ehs_rt:source:=plc", "source"),                                      # not a choice
    ("ehs_rt:source:=bridge", "the bridge drives the pump"),              # a valve scenario
    ("ehs_rt.seconds:=1", "unknown parameter"),                           # the wrong (global) form
])
def test_rt_loop_configuration_errors_exit_2_with_the_reason(override, message):
    from ehs_core.config import find_config
    r = _rt_loop("--params-file", str(find_config("scenarios/ch4_slow_desmo_bc.yaml")), "-p", override)
    out = r.stdout + r.stderr
    assert r.returncode == 2 and "configuration error" in out and message in out, out


def test_bench_runs_end_to_end_and_writes_strict_json():
    """./ehs bench with 1-s runs: every section present, strict JSON, and the telemetry reader got
    every message the loop published (readers matched -> built and sent; none lost)."""
    import json
    import subprocess
    import sys

    def no_nan(s):
        raise AssertionError(f"non-JSON constant {s}")
    r = subprocess.run([sys.executable, "-m", "ehs_bringup.bench", "--seconds", "1", "--reader-seconds", "1",
                        "--bridge-seconds", "1", "--lockstep-runs", "1", "--json"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout, parse_constant=no_nan)
    assert len(d["checks"]) == 8 and all(isinstance(v["meets_target"], bool) for v in d["checks"].values())
    w = d["composed_loop_with_reader"]
    sent = w["ticks"] - w["telemetry_skipped"]
    got = w["telemetry_received"]
    assert got["ehs/sensor_state"] == got["ehs/controller_state"] == got["ehs/truth"] == sent
    assert got["ehs/command"] == sent + 1                    # + the safe command on the way out
    assert d["composed_loop"]["ticks"] == 1001 and d["bare_loop"]["ticks"] == 1000
    b = d["bridge_loop"]
    assert b["ticks"] == 1001 and b["bridge"]["state"] == "inactive" and b["bridge"]["stop_frames_sent"] >= 3
    assert d["offline"]["bit_identical"] in (True, None) and d["offline_eha_ch7"]["bit_identical"] in (True, None)


def test_rt_loop_on_the_bridge_has_estop_and_reset_services(ros, tmp_path):
    """The composed loop's ehs_bridge node offers ~/estop and ~/reset as bridge_node does: estop
    latches the bridge's fault (motor stopped), reset clears it and re-enables the output."""
    import subprocess

    from std_srvs.srv import Trigger

    from conftest import executable
    from ehs_core.config import find_config
    from test_nodes import call_service, wait_for
    log = tmp_path / "rt.log"
    p = subprocess.Popen([executable("ehs_bringup", "rt_loop"), "--ros-args", "--params-file",
                          str(find_config("scenarios/hw_emulated_rt_ch6a_esmobc.yaml")), "-p", "ehs_rt:seconds:=6.0"],
                         stdout=open(log, "w"), stderr=subprocess.STDOUT)
    n = ros.node("rt_estop_client")
    try:
        cli = n.create_client(Trigger, "/ehs_bridge/estop")
        assert wait_for(lambda: cli.service_is_ready(), timeout=20)
        assert wait_for(lambda: "loop done" not in log.read_text() and "bench emulator" in log.read_text())
        r = call_service(n, Trigger, "/ehs_bridge/estop", Trigger.Request())
        assert r.success and "latched" in r.message
        time.sleep(0.3)
        r = call_service(n, Trigger, "/ehs_bridge/reset", Trigger.Request())
        assert r.message.startswith("cleared: e-stop service"), r.message
        assert p.wait(timeout=30) == 0
    finally:
        ros.drop(n)
        if p.poll() is None:
            p.kill()
    out = log.read_text()
    assert "e-stop service: motor stopped" in out and "reset: cleared: e-stop service" in out
    assert "bridge stopped (inactive)" in out                # the fault was cleared; close() stopped it
