"""Issue 6: bags per run, the experiment runner, ./ehs compare, and their error handling."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import short_scenario, start_node, stop_all, wait_for

pytestmark = pytest.mark.ros


def cli(*args, timeout=300):
    p = subprocess.run([sys.executable, "-m", "ehs_tools.cli", *map(str, args)], capture_output=True, text=True,
                       timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def write_experiment(path: Path, runs, duration=0.4, storage="mcap", windows=((0.2, 0.4),)) -> Path:
    doc = {"experiment": {"name": "t", "title": "test comparison", "duration": duration, "storage": storage,
                          "windows": [list(w) for w in windows], "runs": runs}}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A real (short) experiment: two controllers, lockstep over the node graph, bags and report."""
    d = tmp_path_factory.mktemp("exp")
    f = write_experiment(d / "exp.yaml", [{"label": "DESMO-BC", "scenario": "scenarios/ch4_slow_desmo_bc.yaml"},
                                          {"label": "SESO k1=300", "scenario": "scenarios/ch4_slow_seso_bc.yaml",
                                           "controller": {"params": {"k1": 300.0}}}])
    code, out, err = cli("experiment", f, "--out", d / "report", "--json")
    assert code == 0, err[-3000:]
    return d / "report", json.loads(out)


def test_report_folder_holds_table_csv_json_plots_and_one_bag_per_run(report):
    out, res = report
    for name in ("report.md", "metrics.csv", "metrics.json"):
        assert (out / name).is_file()
    for png in ("tracking", "errors", "estimates", "input", "pressures"):
        assert (out / "plots" / f"{png}.png").stat().st_size > 10_000
    assert sorted(p.name for p in (out / "bags").iterdir()) == ["DESMO-BC", "SESO_k1_300"]
    md = (out / "report.md").read_text()
    assert "| DESMO-BC | 0.2-0.4 |" in md and "SESO k1=300" in md
    assert all(v["identical"] for v in res["lockstep_vs_offline"].values())
    # the override reached the controller: the SESO run differs from the scenario's gains
    from ehs_record import bagio
    meta = bagio.custom_data(out / "bags" / "SESO_k1_300")
    assert json.loads(meta["ehs.parameters"])["controller"]["controller_params"]["k1"] == 300.0
    assert "ch4_slow" in meta["ehs.scenario_yaml"]


def test_bags_hold_every_topic_of_every_sample_and_open_with_rosbags(report):
    from rosbags.rosbag2 import Reader

    from ehs_record import bagio
    out, _ = report
    bag = out / "bags" / "DESMO-BC"
    ts = bagio.typestore()
    counts = {}
    with Reader(bag) as r:
        for c, _t, raw in r.messages():
            ts.deserialize_cdr(raw, c.msgtype)             # every message decodes
            counts[c.topic] = counts.get(c.topic, 0) + 1
    for topic in ("/ehs/sensor_state", "/ehs/controller_state", "/ehs/truth", "/ehs/estimate/desmo", "/clock"):
        assert counts[topic] == 401, (topic, counts)
    assert counts["/ehs/command"] >= 401 and counts["/diagnostics"] >= 1 and counts["/ehs/run_done"] == 1


def test_report_numbers_equal_compare_json_on_the_same_bags(report):
    out, res = report
    bags = [out / "bags" / "DESMO-BC", out / "bags" / "SESO_k1_300"]
    code, stdout, err = cli("compare", *bags, "--window", "0.2:0.4", "--json")
    assert code == 0, err
    cmp = json.loads(stdout)
    assert [r["windows"] for r in cmp["runs"]] == [r["windows"] for r in res["runs"]]
    saved = json.loads((out / "metrics.json").read_text())
    assert [r["windows"][0]["M_e"] for r in saved["runs"]] == [r["windows"][0]["M_e"] for r in cmp["runs"]]
    # and they are the thesis metrics of the true error: DESMO-BC beats SESO-BC
    me = {r["label"]: r["windows"][0]["M_e"] for r in cmp["runs"]}
    assert 0 < me["DESMO-BC"] < me["SESO k1=300"]


def _stock_copy_without_start(src: Path, dst: Path, first: int) -> None:
    """A bag as a late stock ``ros2 bag record`` leaves it: no custom data (no run.dt), and the
    per-sample topics only from sample ``first`` on."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    from ehs_record import bagio
    from ehs_ros.wire import sample_of
    ts = bagio.typestore()
    with Reader(src) as r, Writer(dst, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in r.connections}
        for c, t, raw in r.messages():
            if c.msgtype in bagio.PER_SAMPLE_TYPES and sample_of(raw) < first:
                continue
            w.write(conns[c.id], t, raw)


def test_compare_of_a_bag_that_missed_the_start_keeps_sample_time_and_says_what_is_missing(report, tmp_path):
    """Time is t = k dt from the samples' own numbers, not from the first recorded message: a bag
    that misses the first 250 samples has the same metrics in a window it holds whole, and a window
    it holds in part is measured over what it holds, with the lack said (issue 17)."""
    out, _ = report
    whole = out / "bags" / "DESMO-BC"
    late = tmp_path / "late"
    _stock_copy_without_start(whole, late, 250)
    code, stdout, err = cli("compare", whole, late, "--window", "0.3:0.4", "--window", "0.2:0.4", "--json")
    assert code == 0, err
    a, b = json.loads(stdout)["runs"]
    assert b["missing_samples"] == 250 and b["gaps"] == [[0, 249]]
    # 0.3:0.4 (samples 300-400): whole in both, identical numbers
    assert b["windows"][0]["missing_samples"] == 0
    assert b["windows"][0]["M_e"] == a["windows"][0]["M_e"] and b["windows"][0]["samples"] == 101
    # 0.2:0.4 (samples 200-400): the late bag lacks 200-249, and says so
    assert a["windows"][1]["missing_samples"] == 0
    w = b["windows"][1]
    assert w["missing_samples"] == 50 and w["gaps"] == [[200, 249]] and w["samples"] == 151
    assert abs(w["missing_pct"] - 100 * 50 / 201) < 1e-9
    assert "window 0.2:0.4 s lacks 50 of its samples" in err and "200-249" in err


def test_bag_retime_puts_a_lockstep_bag_on_its_sample_time(report, tmp_path):
    """The experiment's bag is stamped on arrival (a lockstep run of 0.4 s takes longer or shorter on
    the wall clock); its retimed copy spans the run's 0.4 s, holds every message byte for byte, and
    keeps QoS, distro and custom data (ros2 bag play then replays it at the run's own rate)."""
    import yaml
    from rosbags.rosbag2 import Reader
    out, _ = report
    src, dst = out / "bags" / "DESMO-BC", tmp_path / "sim"
    code, stdout, err = cli("bag-retime", src, dst)
    assert code == 0, err
    info = yaml.safe_load((dst / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    # 401 commands answer samples 0-400; the controller's exit command (sample 401, stamped 0.401 s) is in
    # the bag when the recorder was still up as the controller left (CI: 0.401 s once)
    assert counts["/ehs/sensor_state"] == 401 and counts["/ehs/command"] in (401, 402), counts
    span = 0.4 + (1e-3 if counts["/ehs/command"] == 402 else 0.0)
    assert abs(info["duration"]["nanoseconds"] * 1e-9 - span) < 1e-6 and info["ros_distro"] == "jazzy"
    with Reader(src) as a, Reader(dst) as b:
        ma = sorted((c.topic, raw) for c, _t, raw in a.messages())
        mb = sorted((c.topic, raw) for c, _t, raw in b.messages())
        qa = {c.topic: c.ext.offered_qos_profiles for c in a.connections}
        qb = {c.topic: c.ext.offered_qos_profiles for c in b.connections}
    assert ma == mb and qa == qb and qa["/ehs/run_done"]
    assert (info["custom_data"] or {}).get("ehs.label") == "DESMO-BC"
    code, _, err = cli("bag-retime", src, dst)
    assert code == 2 and "exists already" in err


def test_compare_rejects_bad_input_with_a_message(report, tmp_path):
    out, _ = report
    code, _, err = cli("compare", tmp_path / "nope")
    assert code == 2 and "no such bag" in err and "Traceback" not in err
    code, _, err = cli("compare", out / "bags" / "DESMO-BC", "--window", "0.3:9")
    assert code == 2 and "outside the run" in err and "Traceback" not in err
    code, _, err = cli("compare", out / "bags" / "DESMO-BC", "--window", "abc")
    assert code == 2 and "T0:T1" in err
    # a valid rosbag2 bag without our topics
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    other = tmp_path / "other"
    with Writer(other, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    code, _, err = cli("compare", other)
    assert code == 2 and "not an ehs run" in err and "/chatter" in err and "Traceback" not in err


def test_experiment_with_an_unknown_controller_fails_before_running(tmp_path):
    f = write_experiment(tmp_path / "bad.yaml", [{"label": "A", "scenario": "scenarios/ch4_slow_desmo_bc.yaml"},
                                                 {"label": "B", "scenario": "scenarios/ch4_slow_desmo_bc.yaml",
                                                  "controller": {"type": "backsteping"}}])
    code, _, err = cli("experiment", f, "--out", tmp_path / "r", timeout=60)
    assert code == 2 and "run 'B'" in err and "backstepping" in err and "Traceback" not in err
    assert not (tmp_path / "r" / "bags").exists()        # nothing ran
    f2 = write_experiment(tmp_path / "bad2.yaml", [{"label": "A", "scenario": "scenarios/ch4_slow_desmo_bc.yaml"}],
                          storage="zip")
    code, _, err = cli("experiment", f2, timeout=60)
    assert code == 2 and "mcap, sqlite3" in err
    # a label too long for a file name (CI's fuzzing: an OSError traceback from the validation's temp file)
    f3 = write_experiment(tmp_path / "bad3.yaml", [{"label": "x" * 400, "scenario": "scenarios/ch4_slow_desmo_bc.yaml"}])
    code, _, err = cli("experiment", f3, "--out", tmp_path / "r3", timeout=60)
    assert code == 2 and "runs[0].label" in err and "at most 80 characters" in err and "Traceback" not in err, err


def test_sigterm_during_a_run_leaves_a_readable_bag(ros, tmp_path):
    """The recorder is stopped with SIGTERM in the middle of a run (sqlite3 storage): the bag
    is closed and holds every message received until then."""
    from ehs_msgs.msg import ControllerState
    from ehs_record import bagio
    from ehs_ros import topics
    f = short_scenario(tmp_path, duration=30.0, name="ch4_slow_desmo_bc.yaml")
    bag = tmp_path / "bag"
    from ehs_tools.procs import executable
    rec = subprocess.Popen([executable("ehs_record", "recorder"), "--ros-args", "-p", f"out:={bag}",
                            "-p", "storage:=sqlite3", "-p", f"scenario:={f}", "-p", "estimates:=[desmo]"],
                           stdout=open(tmp_path / "rec.log", "w"), stderr=subprocess.STDOUT)
    plant = start_node("ehs_plant_sim", "plant_node", f, "-p", "lockstep.wait_for_telemetry:=1",
                       "-p", "lockstep.wait_for_subscribers:=2", log=tmp_path / "p.log")
    ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
    seen = set()
    n = ros.node("sigterm_rec_watch")
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: seen.add(m.sample), topics.TELEMETRY)
    try:
        assert wait_for(lambda: "graph connected" in (tmp_path / "p.log").read_text(), timeout=30)
        # in the middle of the run: well past the first samples, long before its 30,000
        assert wait_for(lambda: len(seen) >= 1500, timeout=60), f"{len(seen)} samples"
        rec.send_signal(signal.SIGTERM)
        assert rec.wait(timeout=20) == 0, (tmp_path / "rec.log").read_text()
    finally:
        ros.drop(n)
        stop_all(plant, ctrl, rec)
    r = bagio.read_run(bag)
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.db3"))
    n = r.topics["ehs/controller_state"]
    assert 100 < n < 30001
    assert r.k == list(range(len(r.k)))                   # no gap up to the stop


@pytest.mark.parametrize("name", sorted(p.name for p in (Path(__file__).resolve().parents[2] / "config" /
                                                          "experiments").glob("*.yaml")))
def test_every_shipped_experiment_validates(name):
    from ehs_tools.experiment import load_experiment
    meta, specs = load_experiment(f"experiments/{name}")
    assert specs and meta["semantics"] == "lockstep"
    assert len({s.label for s in specs}) == len(specs)


def _offline_me_with_encoder(scenario, tmp_path, duration, window):
    """M_e (deg) of the offline sampled run with sensors.encoder enabled, over ``window``."""
    import numpy as np
    from ehs_core.files import find_config
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import load_scenario
    doc = yaml.safe_load(find_config(scenario).read_text())
    doc["/**"]["ros__parameters"]["run"].update(duration=duration, window_t0=window[0], window_t1=window[1])
    doc["ehs_plant"]["ros__parameters"]["sensors"] = {"encoder": {"enabled": True}}
    f = tmp_path / "encoder.yaml"
    f.write_text(yaml.safe_dump(doc, sort_keys=False))
    log = run_offline(load_scenario(f))
    t, e = np.array(log.t), np.degrees(np.array(log.e))
    return float(np.max(np.abs(e[(t >= window[0]) & (t <= window[1])])))


def test_an_experiment_can_run_a_configuration_through_the_hardware_path(tmp_path):
    """plant: hw-emulated runs bridge_node + bench emulator on a virtual CAN bus in place of plant_node."""
    f = write_experiment(tmp_path / "hw.yaml", [
        {"label": "sim", "scenario": "scenarios/ch6a_esmobc.yaml"},
        {"label": "can", "scenario": "scenarios/ch6a_esmobc.yaml", "plant": "hw-emulated"}],
        duration=2.0, windows=((1.0, 2.0),))
    code, out, err = cli("experiment", f, "--out", tmp_path / "r", "--json")
    assert code == 0, err[-3000:]
    res = json.loads(out)
    runs = {r["label"]: r for r in res["runs"]}
    assert runs["sim"]["ground_truth"] and not runs["can"]["ground_truth"]
    assert runs["can"]["samples"] == 2001
    # the hardware path measures the angle with the 5000-ppr x4 encoder; its reference is the offline
    # run of the same scenario with the simulator's encoder quantization (same floor of the angle)
    me_can = runs["can"]["windows"][0]["M_e"]
    me_q = _offline_me_with_encoder("scenarios/ch6a_esmobc.yaml", tmp_path, duration=2.0, window=(1.0, 2.0))
    assert abs(me_can - me_q) <= 0.2 * me_q, (me_q, me_can, runs["sim"]["windows"][0]["M_e"])
    assert list(res["lockstep_vs_offline"]) == ["sim"]


def test_gaps_by_sample_number_with_a_stride_and_a_closing_last():
    """bagio.Gaps, the one gap counter of the tap, the recorder, bag-check and compare: samples every
    ``stride`` (ehs/truth with truth_every), and the tail up to the run's last sample."""
    from ehs_record import bagio
    g = bagio.Gaps(0, 5)
    for k in (0, 5, 15):
        g.see(k)
    assert g.ranges == [(10, 10)] and g.missing() == 1
    assert g.upto(25) == [(10, 10), (20, 25)] and g.missing(25) == 3
    assert bagio.gaps([3, 4, 7], 2, 9) == [(2, 2), (5, 6), (8, 9)]
    assert bagio.gaps([3, 4, 7], 2) == [(2, 2), (5, 6)]
