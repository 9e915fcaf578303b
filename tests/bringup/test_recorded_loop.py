"""Issue 16: recording the composed real-time loop through its telemetry ring (ehs_runtime.telemetry,
ehs_record.tap): every sample in the bag whatever the loop's timing, the loop killed -> the bag still
closed and readable, gaps never silent (the tap and ./ehs compare name them by sample number)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import uuid

import pytest

from conftest import LATCH_OFF, executable, short_scenario, wait_for

pytestmark = pytest.mark.ros


def _rt(scn, *args):
    # these tests are about the recording: a stall of this VM of 10 ms or more (the bare loop sees them too)
    # would latch the loop and end it with exit 4, a safe end with every sample still recorded
    return [executable("ehs_bringup", "rt_loop"), "--ros-args", "--params-file", str(scn),
            *LATCH_OFF, *args]


def _bag_samples(bag):
    from ehs_record import bagio
    run = bagio.read_run(bag)
    return run, bagio.custom_data(bag)


def test_the_recorded_loop_puts_every_sample_in_the_bag(tmp_path):
    """2 s of the composed loop recorded by its tap: samples 0..2000 on every per-sample topic, the
    scenario in the bag, no gap - the record is written on every tick, late or not (the direct
    telemetry sheds late ticks: telemetry_budget_us)."""
    scn = short_scenario(tmp_path, duration=2.0, name="ch4_slow_desmo_bc.yaml")
    bag = tmp_path / "bag"
    r = subprocess.run(_rt(scn, "-p", "ehs_rt:telemetry:=ring", "-p", f"ehs_rt:record:={bag}",
                           "-p", "ehs_rt:tap_publish:=false"), capture_output=True, text=True, timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    assert "none missing" in out and "tap_exit 0" in out, out[-3000:]
    run, meta = _bag_samples(bag)
    assert run.k == list(range(2001))
    assert run.topics["ehs/sensor_state"] == run.topics["ehs/command"] == run.topics["ehs/truth"] == 2001
    assert run.topics["ehs/estimate/desmo"] == 2001
    assert meta["ehs.samples"] == "2001" and json.loads(meta["ehs.gaps"]) == []
    assert "ch4_slow" in meta["ehs.scenario_yaml"]
    # the recorded commands are the loop's: the controller's first command is the offline batch's
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import load_scenario
    off = run_offline(load_scenario(scn))
    assert run.u[0] == off.u[0]
    # the truth of sample k is the plant's state at t_k, as the plant node publishes it (issue 36, item 7:
    # the composed loop numbered the state after the step k, so sample 0 had no truth and bag-check failed)
    assert sorted(run.truth) == list(range(2001))
    assert [run.truth[k][1] for k in range(2)] == off.x2[:2]      # sample 1: the state after the first command
    from ehs_record import bagcheck
    c = bagcheck.check(bag)
    assert c["complete"] and c["last_sample"] == 2000, bagcheck.text(c)


def test_a_killed_loop_leaves_a_closed_bag_without_gaps(tmp_path):
    """kill -9 of the loop's process mid-run: the tap sees its producer gone, writes what the ring
    holds and closes the bag: readable, samples 0..K contiguous."""
    scn = short_scenario(tmp_path, duration=30.0, name="ch4_slow_desmo_bc.yaml")
    bag = tmp_path / "bag"
    log = open(tmp_path / "log.txt", "w+")
    p = subprocess.Popen(_rt(scn, "-p", "ehs_rt:telemetry:=ring", "-p", f"ehs_rt:record:={bag}",
                             "-p", "ehs_rt:tap_publish:=false"), stdout=log, stderr=subprocess.STDOUT)
    try:
        assert wait_for(lambda: (bag / "metadata.yaml").is_file() and "tap on ring" in
                        (tmp_path / "log.txt").read_text(), timeout=60)
        assert wait_for(lambda: _checkpointed(bag) >= 1500, timeout=60)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        assert wait_for(lambda: "bag closed" in (tmp_path / "log.txt").read_text(), timeout=60), \
            (tmp_path / "log.txt").read_text()[-3000:]
    finally:
        if p.poll() is None:
            p.kill()
        log.close()
    text = (tmp_path / "log.txt").read_text()
    assert "the loop's process is gone" in text and "none missing" in text, text[-3000:]
    run, meta = _bag_samples(bag)
    assert len(run.k) >= 1500 and run.k == list(range(len(run.k)))
    assert json.loads(meta["ehs.gaps"]) == []


def _checkpointed(bag) -> int:
    """Samples the bag's last checkpoint holds (its metadata.yaml's controller_state count)."""
    import yaml
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception:  # noqa: BLE001 - being rewritten
        return 0
    for t in info.get("topics_with_message_count") or []:
        if t["topic_metadata"]["name"] == "/ehs/controller_state":
            return t["message_count"]
    return 0


TAP_PRODUCER = r"""
import sys
sys.path.insert(0, sys.argv[3])
from test_telemetry_ring import _ticks
from ehs_runtime.telemetry import MAX_LAYOUT, TelemetryRing, meta_for, pack
import dataclasses
ring = TelemetryRing.create(sys.argv[1], 1024, MAX_LAYOUT)
skip = set(int(v) for v in sys.argv[2].split(","))
for i, (m, out, tr) in enumerate(_ticks("ch4_slow_desmo_bc", 300)):
    if i == 0:
        ring.set_meta(meta_for(out, tr, "backstepping", "valve_voltage", 1e-3, "t"))
        print("ready", flush=True)
        sys.stdin.readline()
    if i not in skip:
        ring.write(pack(ring, m, out.reference, out.command, out.command.u, out.estimates[0], tr, 1.8e9 + i * 1e-3))
ring.close()
sys.stdin.readline()                # alive until the test is done: the tap must see "closed", not "gone"
"""


def _producer(skip: str):
    """TAP_PRODUCER on a fresh ring, leaving out the samples ``skip`` ("-1": none); (ring name, process)."""
    from pathlib import Path
    name = "ehs_test_" + uuid.uuid4().hex[:10]
    here = str(Path(__file__).resolve().parents[1] / "runtime")
    return name, subprocess.Popen([sys.executable, "-c", TAP_PRODUCER, name, skip, here],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def test_the_tap_and_compare_name_the_missing_samples(tmp_path):
    """A stream with holes (samples the loop never handed over): the tap's log and the bag's ehs.gaps
    list them, and ./ehs compare warns with the same sample numbers."""
    name, prod = _producer("0,1,57,200,201,202")
    bag = tmp_path / "gapped"
    try:
        assert prod.stdout.readline().strip() == "ready"
        tap = subprocess.Popen([sys.executable, "-m", "ehs_record.tap", "--ros-args", "-p", f"ring:={name}",
                                "-p", f"out:={bag}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        prod.stdin.write("\n")
        prod.stdin.flush()
        out, _ = tap.communicate(timeout=120)
    finally:
        prod.kill()
    assert tap.returncode == 0, out[-3000:]
    assert "samples missing from the stream (6): 0-1, 57, 200-202" in out, out[-3000:]
    from ehs_record import bagio
    assert json.loads(bagio.custom_data(bag)["ehs.gaps"]) == [[0, 1], [57, 57], [200, 202]]
    r = subprocess.run([sys.executable, "-m", "ehs_tools.cli", "compare", str(bag), "--window", "0.1:0.29"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "6 samples missing from the bag: 0-1, 57, 200-202" in r.stderr
    assert "Samples missing from the bags" in r.stdout


def test_the_tap_publishes_the_topics_for_live_tools(ros, tmp_path):
    """telemetry: ring with tap_publish (the default): the per-sample topics come from the tap's
    process, as the loop published them before."""
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    node = ros.node(f"ehs_test_tap_{uuid.uuid4().hex[:6]}")
    got = []
    node.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: got.append(m.sample),
                             topics.TELEMETRY)
    scn = short_scenario(tmp_path, duration=30.0, name="ch4_slow_desmo_bc.yaml")
    p = subprocess.Popen(_rt(scn, "-p", "ehs_rt:telemetry:=ring"), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        assert wait_for(lambda: len(got) >= 1000, timeout=90)
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=60)
        ros.drop(node)
    assert got == sorted(got) and len(set(got)) == len(got)


def test_the_stock_ros2_bag_record_gets_every_sample_of_the_loop():
    """`ros2 bag record -a` beside the loop with telemetry: ring and tap_wait_for_readers (the settings
    docs/realtime.md gives): the loop stays healthy and the bag holds every sample from sample 0 - the
    per-sample topics may lose some at rosbag2's own short reader history, ehs/loop_batch does not, and
    bagio reads the bag whole. Needs the ros2 CLI with rosbag2 (a Jazzy PC, or tools/roskit here)."""
    import shutil
    if shutil.which("ros2") is None:
        pytest.skip("the ros2 CLI with rosbag2 is not installed (a Jazzy PC has it; here: tools/roskit)")
    from ehs_core.files import find_config
    from ehs_tools.bench import DEFAULT, recorded
    r = recorded(str(find_config(DEFAULT)), 5.0, 0, -1, stock=True)
    assert "skipped" not in r, r
    b = r["bag"]
    assert r["ticks"] == 5001 and b["complete"] and b["samples"] == 5001, b
    assert b["topics"].get("ehs/loop_batch", 0) >= 5001 // 20, b


def test_the_taps_loop_batches_hold_every_sample_and_compare_reads_them(ros, tmp_path):
    """ehs/loop_batch (ehs_msgs/LoopBatch, 20 samples a message): what a recorder with a short history
    keeps complete. Every sample the tap streams is in exactly one batch, in order, and a bag holding
    the batches but only some per-sample messages (ros2 bag record's drops) reads as the tap's own bag."""
    from rclpy.serialization import serialize_message

    from ehs_msgs.msg import (ActuatorCommand, ControllerState, LoopBatch, PlantTruth, SensorState,
                              StateEstimate)
    from ehs_record import bagio
    from ehs_record.bagwriter import BagWriter
    from ehs_ros import topics
    from sensor_msgs.msg import JointState
    node = ros.node(f"ehs_test_batch_{uuid.uuid4().hex[:6]}")
    batches = []
    node.create_subscription(LoopBatch, topics.LOOP_BATCH, batches.append, topics.TELEMETRY)
    for cls, topic in ((SensorState, topics.SENSOR_STATE), (ActuatorCommand, topics.COMMAND),
                       (ControllerState, topics.CONTROLLER_STATE), (StateEstimate, f"{topics.ESTIMATE}/desmo"),
                       (PlantTruth, topics.TRUTH), (JointState, topics.JOINT_STATES)):
        node.create_subscription(cls, topic, lambda m: None, topics.TELEMETRY)   # as ros2 bag record -a
    name, prod = _producer("-1")
    own = tmp_path / "own"
    try:
        assert prod.stdout.readline().strip() == "ready"
        tap = subprocess.Popen([sys.executable, "-m", "ehs_record.tap", "--ros-args", "-p", f"ring:={name}",
                                "-p", f"out:={own}", "-p", "publish:=true", "-p", "wait_for_readers:=15.0"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        prod.stdin.write("\n")
        prod.stdin.flush()
        out, _ = tap.communicate(timeout=120)
        assert tap.returncode == 0, out[-3000:]
        assert wait_for(lambda: sum(b.count for b in batches) >= 300, timeout=30), out[-3000:]
    finally:
        prod.kill()
        ros.drop(node)
    # ours only: the producer stamps its records 1.8e9 + k ms (another test's loop, in the same domain and
    # maybe still draining, stamps the wall clock)
    batches = [b for b in batches if 1_800_000_000 <= b.header.stamp.sec < 1_800_000_001]
    ks = [b.first_sample + i for b in batches for i in range(b.count)]
    assert ks == list(range(300)) and len(batches) == 15, ([(b.first_sample, b.count) for b in batches], out[-3000:])
    assert "published 15 batches of 20" in out
    # a bag as ros2 bag record -a might leave it: every batch, but the per-sample topics with holes
    from rosbags.rosbag2 import Reader
    ts = bagio.typestore()
    partial = tmp_path / "partial"
    w = BagWriter(partial, "mcap")
    w.open()
    conn_b = w.add_connection("/" + topics.LOOP_BATCH, bagio.TOPICS[topics.LOOP_BATCH], typestore=ts)
    for b in batches:
        w.write(conn_b, b.header.stamp.sec * 10**9 + b.header.stamp.nanosec, serialize_message(b))
    r = Reader(own)
    r.open()
    try:
        conns = {}
        for c, t, raw in r.messages():
            if c.topic not in conns:
                conns[c.topic] = w.add_connection(c.topic, c.msgtype, typestore=ts)
            if (t // 10**6) % 7:                     # drop a seventh of every per-sample topic
                w.write(conns[c.topic], t, raw)
    finally:
        r.close()
    w.close()
    a, b = bagio.read_run(own), bagio.read_run(partial)
    assert a.k == b.k == list(range(300))
    for f in ("t", "r", "e_meas", "u", "u_raw", "saturated", "safe", "sensors", "estimates", "truth"):
        assert getattr(a, f) == getattr(b, f), f
    assert a.controller == b.controller == "backstepping"
