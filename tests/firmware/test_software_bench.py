"""The whole bench in software, firmware included (issue 18): the board's firmware logic with its
simulated hardware (firmware/sim_board.py: the EHA plant behind the encoder counter, the ADC and
the MD03 registers), bridge_node and controller_node as three processes on a CAN bus between
processes (loopcan: UDP on 127.0.0.1).  The Ch. 6 slow case through it tracks like the sim plant."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import load_doc, short_scenario, start_node, stop_all, wait_for

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
SIM_BOARD = ROOT / "firmware" / "sim_board.py"


def bench_scenario(tmp_path: Path, duration: float, channel: str, rearm_ramp: float | None = None) -> Path:
    d = load_doc("hw_emulated_ch6a_esmobc.yaml")
    d["/**"]["ros__parameters"]["run"].update(duration=duration, window_t0=duration / 2, window_t1=duration)
    br = d["ehs_bridge"]["ros__parameters"]
    br["can"] = {"interface": "loopcan", "channel": channel}
    br["emulator"] = {"enabled": False}
    # lockstep: the board's 100-ms frames come every 100 samples, i.e. at the run's pace, which a loaded
    # VM slows below real time (CI: 'board heartbeat: none for 364 ms' at board_timeout 0.35 s)
    br["safety"]["board_timeout"] = 5.0
    if rearm_ramp is not None:
        br["safety"]["rearm_ramp"] = rearm_ramp
    f = tmp_path / "fw_bench.yaml"
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    return f


def _lockstep_bench(ros, tmp_path: Path, channel: str, seconds: float, rearm_ramp: float | None = None) -> dict:
    """One lockstep run of board process + controller + bridge: {sample: tracking error}."""
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    tmp_path.mkdir(parents=True, exist_ok=True)
    f = bench_scenario(tmp_path, seconds, channel, rearm_ramp)
    n_samples = int(round(seconds * 1e3))
    got = {}
    n = ros.node(f"fw_bench_collector_{channel}")
    sub = n.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                lambda m: got.__setitem__(m.sample, m.tracking_error), topics.TELEMETRY)
    procs = []
    try:
        board = subprocess.Popen([sys.executable, str(SIM_BOARD), str(f), "--interface", "loopcan",
                                  "--channel", channel], stdout=open(tmp_path / "board.log", "w"),
                                 stderr=subprocess.STDOUT, env=dict(os.environ))
        procs.append(board)
        ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
        procs.append(ctrl)
        assert wait_for(lambda: sub.get_publisher_count() >= 1, timeout=30)
        br = start_node("ehs_hw_bridge", "bridge_node", f, log=tmp_path / "b.log")
        procs.append(br)
        assert br.wait(timeout=300) == 0, (tmp_path / "b.log").read_text()[-2000:]
        assert ctrl.wait(timeout=60) == 0, (tmp_path / "c.log").read_text()[-2000:]
        assert board.wait(timeout=60) == 0, (tmp_path / "board.log").read_text()[-2000:]
    finally:
        ros.drop(n)
        stop_all(*procs)
    log = (tmp_path / "board.log").read_text()
    assert f"'samples': {n_samples}" in log and "'bad_frames': 0" in log, log[-2000:]
    assert f"lockstep run ended at sample {n_samples}" in (tmp_path / "b.log").read_text()
    assert len(got) >= 0.99 * n_samples, len(got)
    return got


def test_the_ch6_slow_case_through_firmware_bridge_and_controller_tracks_like_the_sim_plant(ros, tmp_path,
                                                                                             monkeypatch):
    from ehs_core.metrics import RAD2DEG, tracking_metrics
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import load_scenario
    monkeypatch.setenv("EHS_LOOPCAN_DIR", str(tmp_path / "loopcan"))
    got = _lockstep_bench(ros, tmp_path / "a", "fwbench", 10.0)
    ks = sorted(got)
    m_fw = tracking_metrics([k * 1e-3 for k in ks], [got[k] for k in ks], 5.0, 10.0).scaled(RAD2DEG)
    off = run_offline(load_scenario(short_scenario(tmp_path, duration=10.0, name="ch6a_esmobc.yaml")))
    m_sim = tracking_metrics(off.t, off.e, 5.0, 10.0).scaled(RAD2DEG)
    print(f"\nM_e through firmware + bridge + controller {m_fw.M_e:.4f} deg, sim plant {m_sim.M_e:.4f} deg")
    assert abs(m_fw.M_e - m_sim.M_e) <= 0.2 * m_sim.M_e, (m_fw.M_e, m_sim.M_e)


def test_a_lockstep_run_through_the_firmware_is_deterministic(ros, tmp_path, monkeypatch):
    """Two lockstep runs, the same tracking error at every sample: the board's watchdogs and the
    bridge's heartbeats and re-arm ramp run on the run's clock, not on how the VM schedules three
    processes.  Before, the ramp covered the first 0.5 s of wall time (runs differed from sample
    ~200 on: checked against that code) and a stall of the bridge past the board's 200-ms heartbeat
    window made the board refuse drive commands for a few samples: M_e moved between 0.27 and 0.33
    deg from run to run."""
    monkeypatch.setenv("EHS_LOOPCAN_DIR", str(tmp_path / "loopcan"))
    a = _lockstep_bench(ros, tmp_path / "a", "fwdet_a", 3.0, rearm_ramp=0.5)      # a bench's ramp, at the start
    b = _lockstep_bench(ros, tmp_path / "b", "fwdet_b", 3.0, rearm_ramp=0.5)
    both = sorted(set(a) & set(b))
    assert len(both) >= 2970
    diff = [k for k in both if a[k] != b[k]]
    assert not diff, f"{len(diff)} samples differ, the first {diff[:5]}: {[(a[k], b[k]) for k in diff[:3]]}"


def events(log: Path) -> list:
    return [x for x in log.read_text().splitlines() if "motor stopped" in x or "motor driven" in x]


def _realtime_bench(tmp_path: Path, channel: str) -> Path:
    d = yaml.safe_load(bench_scenario(tmp_path, 60.0, channel).read_text())
    d["/**"]["ros__parameters"]["run"]["mode"] = "realtime"
    # the bridge's own watchdogs at the protocol's defaults (the lockstep file gives them slack)
    d["ehs_bridge"]["ros__parameters"]["safety"].update(command_timeout=0.02, sensor_timeout=0.02)
    f = tmp_path / "fw_bench_rt.yaml"
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    return f


@pytest.mark.parametrize("victim", ["bridge", "controller"])
def test_sigkill_across_processes_leaves_the_motor_stopped(ros, tmp_path, monkeypatch, victim):
    """Real time, three processes on loopcan.  kill -9 of the bridge: nobody on the PC can stop the
    pump, the board's own watchdog does (no MotorCommand for 50 ms / no heartbeat for 200 ms).
    kill -9 of the controller: the bridge's command watchdog stops it with a stop frame (issue 18)."""
    import signal

    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    monkeypatch.setenv("EHS_LOOPCAN_DIR", str(tmp_path / "loopcan"))
    f = _realtime_bench(tmp_path, "fwkill")
    seen = []
    n = ros.node(f"fw_kill_{victim}")
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: seen.append(m.sample), topics.TELEMETRY)
    log = tmp_path / "board.log"
    procs = {}
    try:
        procs["board"] = subprocess.Popen([sys.executable, str(SIM_BOARD), str(f), "--interface", "loopcan",
                                           "--channel", "fwkill", "--realtime", "--seconds", "60"],
                                          stdout=open(log, "w"), stderr=subprocess.STDOUT, env=dict(os.environ))
        procs["controller"] = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
        procs["bridge"] = start_node("ehs_hw_bridge", "bridge_node", f, log=tmp_path / "b.log")
        assert wait_for(lambda: len(seen) >= 2000 and "motor driven" in log.read_text(), timeout=90), \
            (len(seen), log.read_text()[-1500:], (tmp_path / "b.log").read_text()[-1500:])
        before = len(events(log))
        procs[victim].send_signal(signal.SIGKILL)
        procs[victim].wait(timeout=10)
        # the board ends stopped: a stop after the kill, or it was stopped (a zero-speed command) at the kill
        assert wait_for(lambda: events(log) and "motor stopped" in events(log)[-1], timeout=20), log.read_text()[-2000:]
        after = [e for e in events(log)[before:] if "motor stopped" in e]
        want = ("no MotorCommand", "no PC heartbeat") if victim == "bridge" else ("a stop command from the PC",)
        assert not after or any(w in after[0] for w in want), after
        if victim == "controller":
            assert wait_for(lambda: "no command for" in (tmp_path / "b.log").read_text(), timeout=10), \
                (tmp_path / "b.log").read_text()[-2000:]            # the bridge says why it stopped
    finally:
        ros.drop(n)
        stop_all(*procs.values())
