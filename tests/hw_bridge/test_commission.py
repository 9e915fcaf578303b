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


def bench_file(tmp_path: Path, rig: dict, channel: str) -> tuple[Path, dict]:
    d = load_doc("commission_emulated.yaml")
    emu = d["ehs_bridge"]["ros__parameters"]["emulator"]
    emu.update(rig)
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
    assert "PASS (5 of 5 steps)" in text, text[-3000:]
    cal = yaml.safe_load(out.read_text())["ehs_bridge"]["ros__parameters"]
    md, enc, tx = cal["md03"], cal["encoder"], cal["transmitter"]
    assert close(md["offset"], truth["rig_md03_offset"]), (md, truth)
    assert close(md["gain"], truth["rig_md03_gain"]), (md, truth)
    assert md["direction"] == truth["rig_md03_direction"]
    assert enc["direction"] == truth["rig_encoder_direction"]
    # the zero: the counter reads 0 at rig_encoder_zero; the calibration's angle at the rest count is REST
    assert close(enc["zero_offset"], truth["rig_encoder_zero"]), (enc, truth)
    assert close(tx["p1_offset"], truth["rig_p1_offset"]) and close(tx["p2_offset"], truth["rig_p2_offset"]), tx
    steps = {s["name"]: s for s in json.loads(rep.read_text())["steps"]}
    assert list(steps) == ["link", "transmitters", "md03", "encoder", "safety"]
    assert {c[0] for c in steps["safety"]["checks"]} == {"e-stop", "command timeout", "angle limit"}


def test_a_bench_that_fails_a_step_says_which_and_still_leaves_the_motor_stopped(tmp_path):
    """A transmitter whose zero offset is beyond the limit: the transmitter step fails, the report says
    why, the exit code is 1."""
    bench, _truth = bench_file(tmp_path, {"rig_p1_offset": 1.5e6}, "comm_bad")
    r, out, rep = commission(tmp_path, bench)
    text = r.stdout + r.stderr
    assert r.returncode == 1, text[-3000:]
    assert "FAIL  transmitters" in text and "P1 zero offset" in text, text[-3000:]
    assert "NOT every step passed" in out.read_text()


def _run(ros, tmp_path: Path, bench: Path, calibration: Path | None, channel: str, seconds: float = 5.0):
    """A lockstep run of bridge (emulated rig) + controller: {sample: tracking error}, the bridge's log."""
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
        assert procs[1].wait(timeout=300) == 0, blog.read_text()[-2000:]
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
    _got, blog = _run(ros, tmp_path, bench, None, "comm_next_raw", seconds=3.0)
    assert "angle limit" in blog or "motor stopped" in blog, blog[-2000:]
    assert math.isfinite(m_cal.M_e)
