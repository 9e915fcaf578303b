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
    return [x for x in log.read_text().splitlines() if "motor stopped" in x or "motor driven" in x
            or "motor power open" in x]


def _realtime_bench(tmp_path: Path, channel: str) -> Path:
    d = yaml.safe_load(bench_scenario(tmp_path, 60.0, channel).read_text())
    d["/**"]["ros__parameters"]["run"]["mode"] = "realtime"
    # the bridge's own watchdogs at the protocol's defaults (the lockstep file gives them slack)
    d["ehs_bridge"]["ros__parameters"]["safety"].update(command_timeout=0.02, sensor_timeout=0.02)
    # a stall of this VM lets the gravity load sink past the bench's -0.2 rad limit, which then cannot be reset
    # (its cause persists): these trials are about the board's own faults and the watchdogs, not the angle limit
    d["ehs_bridge"]["ros__parameters"]["safety"]["angle_min"] = -0.6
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
        # a stall of this VM can trip the bridge's 20-ms watchdogs before the kill (CI: its latch opened the
        # motor power 1 ms before, so no stop came after the kill and the check could not tell): the kill
        # goes to a bench that drives and has not tripped
        _driven_untripped(n, log)
        before = len(events(log))
        procs[victim].send_signal(signal.SIGKILL)
        procs[victim].wait(timeout=10)
        if victim == "bridge":
            # nobody on the PC can stop it now: the board's own watchdogs open the motor power output (no
            # MotorCommand for 50 ms while the motor turns, or no heartbeat for 200 ms while the power is on),
            # and that stop must come after the kill (7ac98a3's check passed when none came)
            assert wait_for(lambda: any("motor power open" in e for e in events(log)[before:]), timeout=20), \
                log.read_text()[-2000:]
            opened = next(e for e in events(log)[before:] if "motor power open" in e)
            assert "no MotorCommand" in opened or "no PC heartbeat" in opened, opened
        else:
            # the bridge's command watchdog: its stop frames reach the board (or it was stopped already);
            # the bridge then latches its fault and its heartbeat (State 3) makes the board open the motor
            # power too, so the last event is a stop or the power opening, never a drive
            assert wait_for(lambda: events(log) and "motor driven" not in events(log)[-1], timeout=20), \
                log.read_text()[-2000:]
            after = [e for e in events(log)[before:] if "motor stopped" in e]
            assert not after or "a stop command from the PC" in after[0], after
        if victim == "controller":
            assert wait_for(lambda: "no command for" in (tmp_path / "b.log").read_text(), timeout=10), \
                (tmp_path / "b.log").read_text()[-2000:]            # the bridge says why it stopped
    finally:
        ros.drop(n)
        stop_all(*procs.values())


def _board_line(log: Path, pattern: str, after: int = 0):
    """(wall time, sample) of the first board log line matching ``pattern`` after char ``after``."""
    import re
    m = re.search(r"sim_board: \[t=([0-9.]+)\] " + pattern + r".*? at sample (\d+)", log.read_text()[after:])
    return (float(m.group(1)), int(m.group(2))) if m else None


def _driven_untripped(ros_node, log: Path, tries: int = 3) -> None:
    """Return while the board drives the motor and nothing has tripped since it first did.  A stall of
    this VM can trip the bridge's 20-ms watchdogs first (its latch opens the board's motor power): then
    the bridge is reset (one operator action) and the motor driven again, up to ``tries`` times; a fault
    injected into a tripped bench would test nothing."""
    since = max(log.read_text().find("motor driven"), 0)            # 0: it never drove yet

    def tripped():
        return "motor power open" in log.read_text()[since:]

    def driven():
        return bool(events(log)) and "motor driven" in events(log)[-1]

    for _ in range(tries):
        wait_for(lambda: tripped() or driven(), timeout=20)
        if driven() and not tripped():
            return
        since = len(log.read_text())
        # refused while the stall's cause (a sensor timeout) is present: asked again until it is taken
        wait_for(lambda: _call(ros_node, "/ehs_bridge/reset").success, timeout=10, step=0.5)
        wait_for(lambda: "motor driven" in log.read_text()[since:], timeout=20)
    raise AssertionError(f"the bench tripped by itself {tries} times: {log.read_text()[-1500:]}")


def _call(ros_node, name):
    from std_srvs.srv import Trigger

    from conftest import call_service
    return call_service(ros_node, Trigger, name, Trigger.Request())


@pytest.mark.parametrize("fault", ["reset", "i2c", "hang"])
def test_a_board_side_fault_mid_run_stops_the_pump_on_the_board(ros, tmp_path, monkeypatch, fault):
    """Real time, the three processes on loopcan, the motor driven; then a fault of the board's own,
    injected through sim_board's --fault-file (the firmware's logic is the board):

    * reset: the board resets (a brown-out, its button) while the MD03 holds a drive command - its boot
      writes the MD03's stop in the same sample, the bridge latches "board rebooted" and refuses to drive
      until homed (the reset's reply says so);
    * i2c: the MD03 stops answering - the motor power output opens within one sample, the fault is
      latched on the board and reported (HeartbeatBoard State 3, BoardStatus.Fault), the bridge trips on it;
    * hang: the main loop hangs - machine.WDT resets the board within 100 ms, then the boot stop."""
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    monkeypatch.setenv("EHS_LOOPCAN_DIR", str(tmp_path / "loopcan"))
    f = _realtime_bench(tmp_path, f"fwbf_{fault}")
    seen = []
    n = ros.node(f"fw_board_fault_{fault}")
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: seen.append(m.sample), topics.TELEMETRY)
    log, blog = tmp_path / "board.log", tmp_path / "b.log"
    ff = tmp_path / "fault"
    procs = {}
    try:
        procs["board"] = subprocess.Popen([sys.executable, str(SIM_BOARD), str(f), "--interface", "loopcan",
                                           "--channel", f"fwbf_{fault}", "--realtime", "--seconds", "60",
                                           "--fault-file", str(ff)],
                                          stdout=open(log, "w"), stderr=subprocess.STDOUT, env=dict(os.environ))
        procs["controller"] = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
        procs["bridge"] = start_node("ehs_hw_bridge", "bridge_node", f, log=blog)
        # driven - or latched before it ever drove (a stall of this VM at the start tripped the board's
        # 200-ms heartbeat watchdog once in CI): _driven_untripped resets the bench and drives it again
        assert wait_for(lambda: len(seen) >= 2000 and ("motor driven" in log.read_text()
                                                       or "fault latched on the board" in log.read_text()),
                        timeout=90), (len(seen), log.read_text()[-1500:], blog.read_text()[-1500:])
        _driven_untripped(n, log)                                   # the MD03 holds a drive command now
        mark = len(log.read_text())
        ff.with_suffix(".tmp").write_text(fault)
        ff.with_suffix(".tmp").replace(ff)                          # whole, at once
        assert wait_for(lambda: _board_line(log, "injected " + fault, mark) is not None, timeout=10), \
            log.read_text()[-1500:]
        t_inj, k_inj = _board_line(log, "injected " + fault, mark)
        if fault in ("reset", "hang"):
            assert wait_for(lambda: _board_line(log, r"boot 2 \(reset cause", mark) is not None, timeout=10), \
                log.read_text()[-2000:]
            text = log.read_text()[mark:]
            boot = text[text.index("boot 2 ("):].splitlines()[0]
            t_boot, k_boot = _board_line(log, r"boot 2 \(reset cause", mark)
            assert "MD03 command 0, speed 0; motor power open" in boot, boot       # the boot stop, written
            if fault == "reset":
                held = text[text.index("reset (cause 2)"):].splitlines()[0]
                # the MD03 holds a drive command - or a stop: the controller's command crosses zero now and
                # then (the PC's own stop frame a sample before the reset); the boot stop is written either way
                assert "the MD03 holds command" in held, held
                assert k_boot - k_inj <= 1, (k_inj, k_boot)                       # within one sample
            else:
                assert "watchdog: no feed for 50 ms" in text and "reset (cause 3)" in text
                # machine.WDT, within 100 ms; at least its 50 ms less the sample clock's slack in real time
                # on this VM (47 samples seen)
                assert 40 <= k_boot - k_inj <= 100, (k_inj, k_boot)
            # the bridge saw the new boot id: latched, and it will not drive until homed.  A hang can also
            # trip the board's own 50-ms MotorCommand watchdog just before its 50-ms WDT resets it (CI: the
            # board reported "no MotorCommand" first): the bridge has latched that, and the reboot joins it
            # ("latched fault: board rebooted ..., after: board: fault latched on the board ...")
            assert wait_for(lambda: "motor stopped: board rebooted" in blog.read_text()
                            or "latched fault: board rebooted" in blog.read_text(), timeout=10), \
                blog.read_text()[-2000:]
            # a stall of this VM (no EncoderCounts for 300 ms) is a cause present then: asked again until it is not
            replies = []
            wait_for(lambda: "its cause is still present: sensor timeout" not in
                     (replies.append(_call(n, "/ehs_bridge/reset")) or replies[-1]).message, timeout=1.2, step=0.5)
            r = replies[-1]
            assert not r.success and "cleared: board rebooted" in r.message, r.message
            assert "the output stays disabled: encoder not homed since board rebooted" in r.message, r.message
        else:
            assert wait_for(lambda: _board_line(log, "motor power open", mark) is not None, timeout=10), \
                log.read_text()[-2000:]
            t_open, k_open = _board_line(log, "motor power open", mark)
            # at the board's next MD03 write: the next sample's command, or the one after when the PC's command
            # for the injection's sample was on its way already (2 samples seen in real time on this VM)
            assert k_open - k_inj <= 2, (k_inj, k_open)
            line = log.read_text()[mark:]
            assert "motor power open" in line and "(I2C error)" in line, line[-800:]
            assert wait_for(lambda: "fault latched on the board (I2C error with the MD03" in blog.read_text(),
                            timeout=10), blog.read_text()[-2000:]
    finally:
        ros.drop(n)
        stop_all(*procs.values())
    if fault in ("reset", "hang"):
        # nothing homes the rebooted board in this trial: the bridge may not drive it to the end of the run (a
        # window that ends with the processes, not a fixed 1-s sleep after the reset reply)
        text = log.read_text()
        assert "motor driven" not in text[text.index("boot 2 ("):], "the bridge drove the rebooted board before homing"
