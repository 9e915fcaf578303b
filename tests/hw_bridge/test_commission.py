"""Commissioning (issue 18): on the emulated bench, whose rig differs from the bridge's default
calibration, `commission` finds the injected dead band, gain, transmitter offsets, encoder and
motor directions and the encoder's zero, passes the safety chain, and writes a calibration file
that the next run uses (without it the same run cannot track)."""
from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
import yaml

from conftest import load_doc, start_node, stop_all, wait_for

pytestmark = pytest.mark.ros
REST = 0.08726646259971647          # the plant's initial angle: where the load stands

RIGS = {
    # the shipped example: MD03 dead band 24, gain 0.85; the encoder wired backwards; offsets +0.25/-0.15 MPa
    "shipped": {},
    # another rig: the motor wired backwards, the encoder right, other offsets and another dead band
    "motor_reversed": {"rig_md03_offset": 15.0, "rig_md03_gain": 0.72, "rig_md03_direction": -1.0,
                       "rig_encoder_direction": 1.0, "rig_p1_offset": -1.0e5, "rig_p2_offset": 3.0e5},
}


def bench_file(tmp_path: Path, rig: dict, channel: str, settings: dict | None = None,
               plant: dict | None = None) -> tuple[Path, dict]:
    d = load_doc("commission_emulated.yaml")
    emu = d["ehs_bridge"]["ros__parameters"]["emulator"]
    # the emulated board runs in the commissioning process (one GIL with the PC side): on this 2-core VM under
    # load its 50-ms MotorCommand watchdog tripped in 3 of 3 commissioning runs of one CI (reproduced here
    # with two busy loops beside it).  These tests are of commissioning, not of the board's timing (that is
    # tests/firmware and ./ehs bench-safety): its command watchdog is 0.5 s here, above the heartbeat's
    # 200 ms, so that "the PC heartbeat stops" trips on the heartbeat, as a real board would
    emu["board_command_timeout"] = 0.5
    emu.update(rig)
    d["ehs_commission"]["ros__parameters"].update(settings or {})
    d["ehs_plant"]["ros__parameters"]["plant"]["params"].update(plant or {})
    d["ehs_bridge"]["ros__parameters"]["can"]["channel"] = channel
    f = tmp_path / f"bench_{channel}.yaml"
    emu["scenario"] = str(f)
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    return f, emu


def commission(tmp_path: Path, bench: Path):
    from conftest import executable
    out, rep = tmp_path / "calibration.yaml", tmp_path / "report.json"
    r = subprocess.run([executable("ehs_hw_bridge", "commission"), str(bench), "--out", str(out), "--report", str(rep)],
                       capture_output=True, text=True, timeout=600)
    return r, out, rep


def close(got, want, rel=0.05):
    return abs(got - want) <= rel * abs(want)


@pytest.mark.parametrize("rig", list(RIGS))
def test_commissioning_the_emulated_bench_finds_what_was_injected(tmp_path, rig):
    import json
    bench, truth = bench_file(tmp_path, RIGS[rig], f"comm_{rig}")
    r, out, rep = commission(tmp_path, bench)
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    assert "PASS (7 of 7 steps)" in text, text[-3000:]
    cal = yaml.safe_load(out.read_text())["ehs_bridge"]["ros__parameters"]
    md, enc, tx = cal["md03"], cal["encoder"], cal["transmitter"]
    assert close(md["offset"], truth["rig_md03_offset"]), (md, truth)
    assert close(md["gain"], truth["rig_md03_gain"]), (md, truth)
    assert md["direction"] == truth["rig_md03_direction"]
    assert enc["direction"] == truth["rig_encoder_direction"]
    # the zero: the counter reads 0 at rig_encoder_zero; the calibration's angle at the rest count is REST
    assert close(enc["zero_offset"], truth["rig_encoder_zero"]), (enc, truth)
    assert close(tx["p1_offset"], truth["rig_p1_offset"]) and close(tx["p2_offset"], truth["rig_p2_offset"]), tx
    report = json.loads(rep.read_text())
    steps = {s["name"]: s for s in report["steps"]}
    assert list(steps) == ["link", "transmitters", "leakage", "md03", "encoder", "homing", "safety"]
    assert {c[0] for c in steps["safety"]["checks"]} == {"e-stop", "command timeout", "angle limit", "pressure limit",
                                                          "board watchdog (no PC heartbeat)", "hardwired e-stop"}
    # the leakage measured apart from the gain (the rig's true C_t is the nominal one here)
    assert close(steps["leakage"]["values"]["C_t"], 4.267e-12, rel=0.05), steps["leakage"]["values"]
    # the homing result, in the calibration: the index's angle (the rig's is 0.3 rad)
    assert cal["homing"]["enabled"] is True and abs(cal["homing"]["index_angle"] - truth["rig_index_angle"]) < 2e-3
    assert 0 <= cal["homing"]["boot_id"] <= 0xFFFF             # the board's boot the zero belongs to
    assert "motor power output open" in report["rig_state"], report["rig_state"]


FAILURES = {
    # name: (emulator, ehs_commission, plant parameters, the failed step, what its report says)
    "transmitter 0 mA (a broken wire)": ({"rig_p1_current": 0.0}, {}, {}, "link", "P1 reading valid"),
    "transmitter 22 mA (a short)": ({"rig_p2_current": 22.0}, {}, {}, "link", "P2 reading valid"),
    "transmitter pinned at 3.8 mA": ({"rig_p1_current": 3.8}, {}, {}, "transmitters", "P1 not pinned"),
    "reversed encoder": ({}, {"encoder_direction": 1.0}, {}, "encoder", "A and B swapped"),
    "a motor that does not turn": ({"rig_md03_offset": 242.0}, {}, {}, "leakage", "the pump builds leak_dp"),
    # (the actuator displaces 1 % of its volume: the pressure builds, nothing moves - as a closed valve)
    "a blocked circuit": ({}, {}, {"D_A": 5.8442e-8}, "encoder", "a blocked circuit"),
    "a board fault mid-step": ({"faults": ["8.0:i2c"]}, {}, {}, "leakage|md03", "board: fault latched on the board (I2C"),
    "the PC heartbeat stops": ({"faults": ["8.0:heartbeat-lost"]}, {}, {}, "leakage|md03", "no PC heartbeat"),
}


@pytest.mark.parametrize("case", list(FAILURES))
def test_a_faulty_rig_fails_commissioning_with_its_reason_the_pump_stopped_and_nothing_moved_far(tmp_path, case):
    """Each fault of the rig ends commissioning at the step that meets it (later steps do not run), with the
    reason in the report, exit 1, the pump stopped and the board's motor power open, and the actuator
    never beyond a step's window (issue 29)."""
    import json
    import re
    emu, settings, plant, step, why = FAILURES[case]
    bench, _truth = bench_file(tmp_path, emu, f"comm_f{abs(hash(case)) % 10000}", settings, plant)
    r, _out, rep = commission(tmp_path, bench)
    text = r.stdout + r.stderr
    assert r.returncode == 1, text[-3000:]
    report = json.loads(rep.read_text())
    failed = [st for st in report["steps"] if not st["passed"]]
    assert len(failed) == 1 and re.fullmatch(step, failed[0]["name"]), (failed, text[-2000:])
    assert report["steps"][-1]["name"] == failed[0]["name"]          # nothing ran after it
    assert why in json.dumps(failed[0]["checks"]), failed[0]["checks"]
    assert "pump commanded stopped" in report["rig_state"] and "motor power output open" in report["rig_state"], \
        report["rig_state"]
    assert report["excursion_rad"] <= 0.3 + 0.01, report["excursion_rad"]          # the window (ehs_commission.window)


def test_a_bench_that_fails_a_step_says_which_and_still_leaves_the_motor_stopped(tmp_path):
    """A transmitter whose zero offset is beyond the limit: the transmitter step fails, the report says
    why, the exit code is 1."""
    bench, _truth = bench_file(tmp_path, {"rig_p1_offset": 1.5e6}, "comm_bad")
    r, out, rep = commission(tmp_path, bench)
    text = r.stdout + r.stderr
    assert r.returncode == 1, text[-3000:]
    assert "FAIL  transmitters" in text and "P1 zero offset" in text, text[-3000:]
    assert "NOT every step passed" in out.read_text()


def _run(ros, tmp_path: Path, bench: Path, calibration: Path | None, channel: str, seconds: float = 5.0,
         expect: int = 0):
    """A lockstep run of bridge (emulated rig) + controller: {sample: tracking error}, the bridge's log.
    ``expect``: the bridge's exit code (4: it ends latched in a safety fault)."""
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    d = yaml.safe_load(bench.read_text())
    d["/**"]["ros__parameters"]["run"].update(mode="lockstep", duration=seconds, window_t0=seconds / 2,
                                             window_t1=seconds)
    br = d["ehs_bridge"]["ros__parameters"]
    br["can"]["channel"] = channel
    br["safety"].update(command_timeout=1.0, sensor_timeout=2.0, board_timeout=5.0, rearm_ramp=0.0)
    f = tmp_path / f"run_{channel}.yaml"
    br["emulator"]["scenario"] = str(f)
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    files = [f] if calibration is None else [f, "--params-file", calibration]
    got = {}
    n = ros.node(f"comm_run_{channel}")
    sub = n.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                lambda m: got.__setitem__(m.sample, m.tracking_error), topics.TELEMETRY)
    blog = tmp_path / f"b_{channel}.log"
    procs = []
    try:
        procs.append(start_node("ehs_controllers", "controller_node", f, log=tmp_path / f"c_{channel}.log"))
        assert wait_for(lambda: sub.get_publisher_count() >= 1, timeout=30)
        procs.append(start_node("ehs_hw_bridge", "bridge_node", *files, log=blog))
        assert procs[1].wait(timeout=300) == expect, blog.read_text()[-2000:]
    finally:
        ros.drop(n)
        stop_all(*procs)
    return got, blog.read_text()


def test_the_run_after_commissioning_uses_the_calibration(ros, tmp_path):
    """Commission the shipped rig, then run the Ch. 6 slow case on it twice: with the calibration file
    after the bench file it tracks like the sim plant; without it (the encoder wired backwards, the
    dead band unknown) the loop runs away and the bridge's angle limit stops it."""
    from ehs_core.metrics import RAD2DEG, tracking_metrics
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import load_scenario
    bench, _truth = bench_file(tmp_path, {}, "comm_next")
    r, cal, _rep = commission(tmp_path, bench)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    got, blog = _run(ros, tmp_path, bench, cal, "comm_next_cal")
    assert "angle limit" not in blog and "motor stopped" not in blog, blog[-2000:]
    ks = sorted(got)
    assert len(ks) >= 4900
    m_cal = tracking_metrics([k * 1e-3 for k in ks], [got[k] for k in ks], 2.5, 5.0).scaled(RAD2DEG)
    d = yaml.safe_load(bench.read_text())
    d["/**"]["ros__parameters"]["run"].update(mode="lockstep", duration=5.0, window_t0=2.5, window_t1=5.0)
    d["ehs_plant"]["ros__parameters"]["sensors"] = {"encoder": {"enabled": True}}
    sim_f = tmp_path / "sim.yaml"
    sim_f.write_text(yaml.safe_dump(d, sort_keys=False))
    off = run_offline(load_scenario(sim_f))
    m_sim = tracking_metrics(off.t, off.e, 2.5, 5.0).scaled(RAD2DEG)
    print(f"\nM_e calibrated bench {m_cal.M_e:.4f} deg, sim plant {m_sim.M_e:.4f} deg")
    assert abs(m_cal.M_e - m_sim.M_e) <= 0.2 * m_sim.M_e, (m_cal.M_e, m_sim.M_e)
    _got, blog = _run(ros, tmp_path, bench, None, "comm_next_raw", seconds=3.0, expect=4)    # ends latched
    assert "angle limit" in blog or "motor stopped" in blog, blog[-2000:]
    assert math.isfinite(m_cal.M_e)


def test_the_per_sample_guard_refuses_nan_invalid_high_and_fast_rising_pressures():
    """The guard every commissioning sample passes (checked at 1 kHz): a NaN pressure (the old staircase
    compared NaN, always false, and climbed on), an invalid 4-20 mA reading, a pressure above the relief
    setting less the margin, a rise faster than rise_max, and a move out of the step's window."""
    from types import SimpleNamespace

    from ehs_hw_bridge.commission import CommissionError, CommissionParams, Guard, Sample
    s = CommissionParams()
    core = SimpleNamespace(p_valid=(True, True), currents=(8.0, 6.0))
    c = SimpleNamespace(s=s, core=core, cpr=20000, board_problem=lambda: "")

    def run(ps, counts=None, board=""):
        c.board_problem = lambda: board
        g = Guard(c, window_counts=100)
        for k, p in enumerate(ps):
            g.check(Sample(k, k * 1e-3, 0 if counts is None else counts[k], 8.0, 6.0, p, 1e5))
    run([2e6] * 10)                                                    # healthy: no error
    with pytest.raises(CommissionError, match="NaN"):
        run([2e6, math.nan])
    core.p_valid = (False, True)
    with pytest.raises(CommissionError, match="transmitter P1: an invalid reading"):
        run([2e6])
    core.p_valid = (True, True)
    guard = s.relief_pressure - s.pressure_margin
    run([guard - 1.0])
    with pytest.raises(CommissionError, match="above the guard"):
        run([guard + 1.0])
    slow = [1e6 + k * 0.5 * s.rise_max * 1e-3 for k in range(20)]    # half the limit: passes
    run(slow)
    with pytest.raises(CommissionError, match="rises at"):
        run([1e6 + k * 2.0 * s.rise_max * 1e-3 for k in range(20)])
    with pytest.raises(CommissionError, match="left the step's window"):
        run([2e6] * 3, counts=[0, 50, 101])
    with pytest.raises(CommissionError, match="board: fault"):
        run([2e6], board="board: fault latched on the board (I2C error)")


def test_a_staircase_hold_cut_short_by_a_stall_is_held_again_twice_at_most():
    """A hold that got too few samples (a stall of the board or this PC, as CI's VM produced: 'only 113
    samples in a 0.3-s step') is held again, and only a third short hold fails the step; the rig's
    answers are untouched (the same bytes, the same points)."""
    from ehs_hw_bridge.commission import CommissionError, CommissionParams, Commissioning, Sample

    def procedure(short_holds):
        c = Commissioning.__new__(Commissioning)
        c.s = CommissionParams(byte_max=8, step=4)
        c.dt, c.cpr, c.logs, c.holds = 1e-3, 20000, [], []
        c.log = c.logs.append
        c.stop_motor = lambda _s: None
        c._pump = lambda xs, phi: (10.0 * xs[-1].k, 1e5)

        def run(seconds, command, until=None, guard=None):
            short = short_holds.pop(0) if short_holds else False
            n = 100 if short else int(seconds / c.dt)
            xs = []
            for k in range(n):
                xs.append(Sample(k, k * c.dt, 0, 8.0, 6.0, 2e6, 1e5))
                c.holds.append(command(xs[-1]))
            return xs
        c.run = run
        return c

    full = procedure([])
    points, moved = full._staircase(1, 0.0)
    assert [b for b, _w, _dp in points] == [0, 4, 8] and moved is None and not full.logs
    # the byte-4 hold stalls once, then twice: held again, the same points as the full run
    for stalls in ([False, True], [False, True, True]):
        c = procedure(list(stalls))
        assert c._staircase(1, 0.0) == (points, None)
        assert sum("held again" in m for m in c.logs) == stalls.count(True), c.logs
    with pytest.raises(CommissionError, match="three times"):
        procedure([False, True, True, True])._staircase(1, 0.0)
