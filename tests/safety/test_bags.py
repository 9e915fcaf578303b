"""Rule 5: a killed run keeps its bag.

The recorder is the real ``ehs_record recorder`` executable; messages come from a publisher in this
process (or a real lockstep run).  Before issue 14 a recorder killed with -9 left an MCAP bag with
no metadata.yaml and without its last chunk (about 1 s), an sqlite3 bag empty, and a full disk gave
a traceback.  The time bound (at most 0.5 s lost) is measured by ``./ehs bench --safety``
(docs/safety.md); here the events: the bag is readable and holds every message its last checkpoint
counted, before the kill."""
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import yaml

from conftest import executable, run_to_exit, stop_all, wait_for, write_sample_bag

pytestmark = pytest.mark.ros


def _recorder(bag: Path, storage: str, log: Path, preexec=None, *extra):
    cmd = [executable("ehs_record", "recorder"), "--ros-args", "-p", f"out:={bag}", "-p", f"storage:={storage}",
           *extra]
    return subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT, preexec_fn=preexec)


def _metadata_count(bag: Path) -> int:
    try:
        md = yaml.safe_load((bag / "metadata.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return -1
    return md["rosbag2_bagfile_information"]["message_count"] if md else -1


def _bag_samples(bag: Path, topic="/ehs/controller_state") -> list:
    from rosbags.rosbag2 import Reader

    from ehs_record import bagio
    ts = bagio.typestore()
    out = []
    with Reader(bag) as r:
        for c, _t, raw in r.messages():
            if c.topic == topic:
                out.append(ts.deserialize_cdr(raw, c.msgtype).sample)
    return out


class Publisher:
    """ControllerState at about 1 kHz from this process, until stopped."""

    def __init__(self, ros):
        from ehs_msgs.msg import ControllerState
        from ehs_ros import topics
        self.ros = ros
        self.node = ros.node(f"bag_pub_{os.getpid()}_{time.monotonic_ns() % 100000}")
        self.pub = self.node.create_publisher(ControllerState, topics.CONTROLLER_STATE, topics.TELEMETRY)
        self.msg = ControllerState()
        self.k = 0
        self.stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.is_set():
            self.msg.sample = self.k
            self.pub.publish(self.msg)
            self.k += 1
            time.sleep(0.001)

    def start(self):
        assert wait_for(lambda: self.pub.get_subscription_count() > 0, timeout=30), "recorder not matched"
        self.th.start()

    def close(self):
        self.stop.set()
        if self.th.is_alive():
            self.th.join(timeout=5)
        self.ros.drop(self.node)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_recorder_killed_with_sigkill_leaves_a_readable_bag(ros, tmp_path, storage):
    bag = tmp_path / "bag"
    rec = _recorder(bag, storage, tmp_path / "rec.log")
    pub = Publisher(ros)
    try:
        pub.start()
        # the event: two checkpoints that counted messages, the second later than the first
        assert wait_for(lambda: _metadata_count(bag) > 200, timeout=60), (tmp_path / "rec.log").read_text()
        first = _metadata_count(bag)
        assert wait_for(lambda: _metadata_count(bag) > first, timeout=60)
        checkpointed = _metadata_count(bag)
        os.kill(rec.pid, signal.SIGKILL)                  # while messages still flow
        rec.wait(timeout=30)
        sent = pub.k
    finally:
        pub.close()
        if rec.poll() is None:
            rec.kill()
    samples = _bag_samples(bag)                          # rosbags opens it as it is: no repair step
    assert len(samples) >= checkpointed, (len(samples), checkpointed)
    assert samples == sorted(samples) and len(set(samples)) == len(samples)
    assert 0 < len(samples) <= sent
    md = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert md["ros_distro"] == "jazzy" and md["storage_identifier"] == storage
    # and the bag's own index agrees with what it holds
    assert md["message_count"] <= len(samples)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_full_disk_stops_the_recorder_with_a_clear_error_and_keeps_the_bag(ros, tmp_path, storage):
    """RLIMIT_FSIZE stands in for a full disk: the write fails with EFBIG (Python ignores SIGXFSZ)."""
    import resource
    bag = tmp_path / "bag"
    limit = 256 * 1024

    def small_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    log = tmp_path / "rec.log"
    rec = _recorder(bag, storage, log, small_disk)
    pub = Publisher(ros)
    try:
        pub.start()
        code, _ = run_to_exit(rec, timeout=120)
        assert pub.th.is_alive()                          # the publishing side never noticed
    finally:
        pub.close()
    text = log.read_text()
    assert code == 1, text[-2000:]
    assert "cannot write" in text and "recording stopped" in text and "Traceback" not in text, text[-2000:]
    samples = _bag_samples(bag)
    assert len(samples) > 0 and samples == sorted(samples)
    assert _metadata_count(bag) <= len(samples)


def test_a_recorder_that_fails_does_not_stop_a_lockstep_run(tmp_path):
    """The plant holds its samples while the recorder lags (max_recorder_lag); a recorder that dies of a
    full disk stops holding it back: the run completes."""
    import resource

    from conftest import short_scenario, start_node
    scn = short_scenario(tmp_path, duration=3.0, name="ch6a_pid.yaml")
    bag = tmp_path / "bag"
    limit = 96 * 1024

    def small_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    rec = _recorder(bag, "mcap", tmp_path / "rec.log", small_disk, "-p", f"scenario:={scn}")
    ctrl = start_node("ehs_controllers", "controller_node", scn, log=tmp_path / "ctrl.log")
    plant = start_node("ehs_plant_sim", "plant_node", scn, log=tmp_path / "plant.log")
    try:
        assert plant.wait(timeout=300) == 0, (tmp_path / "plant.log").read_text()[-2000:]
        assert rec.wait(timeout=60) == 1, (tmp_path / "rec.log").read_text()[-2000:]
    finally:
        stop_all(rec, ctrl, plant)
    assert "samples" in (tmp_path / "plant.log").read_text()
    assert "recording stopped" in (tmp_path / "rec.log").read_text()
    # readable, and what it holds is contiguous up to the last checkpoint that fitted (how much depends on
    # how many samples arrived between two checkpoints: possibly none, under load; the amount is
    # test_a_disk_that_fills_while_a_chunk_is_written_leaves_the_last_checkpoint's business; where it
    # starts is issue 17's: this recorder can miss the first samples of a lockstep run)
    ks = _bag_samples(bag)
    assert ks == list(range(ks[0], ks[0] + len(ks))) if ks else True


@pytest.mark.parametrize("out, why", [("/proc/ehs_bag", "cannot create the bag"),
                                      ("EXISTS", "exists already")])
def test_an_unwritable_or_existing_output_folder_is_a_clear_error(tmp_path, out, why):
    if out == "EXISTS":
        out = str(tmp_path)
    rec = _recorder(Path(out), "mcap", tmp_path / "rec.log")
    code, _ = run_to_exit(rec, timeout=60)
    text = (tmp_path / "rec.log").read_text()
    assert code == 2 and why in text and "Traceback" not in text, text[-2000:]


# ------------------------------------------------------------------------------------ bag-repair
@pytest.mark.parametrize("damage", ["half_a_chunk", "no_metadata", "no_end"])
def test_bag_repair_rebuilds_the_end_of_an_mcap_bag_whose_writer_died(tmp_path, damage):
    bag = tmp_path / "bag"
    w = write_sample_bag(bag, "mcap", 350)                      # 300 checkpointed, 50 in the open chunk
    f = bag / "bag.mcap"
    if damage == "half_a_chunk":                          # the writer died while writing a chunk
        w.w.storage.close_chunk()
        w.w.storage.bio.flush()
        size = f.stat().st_size
        os.truncate(f, size - 100)
    elif damage == "no_metadata":
        (bag / "metadata.yaml").unlink()
    else:                                                 # a writer without checkpoints: no end at all
        data = f.read_bytes()
        f.write_bytes(data[:data.rfind(b"\x0f")])          # drop the provisional end (DataEnd, footer, magic)
    r = subprocess.run([executable("ehs_record", "bag_repair"), str(bag)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    samples = _bag_samples(bag)
    assert samples[:300] == list(range(300)), samples[:5]
    assert _metadata_count(bag) == len(samples)


def test_bag_repair_of_a_killed_sqlite3_bag_rolls_back_and_counts(tmp_path):
    bag = tmp_path / "bag"
    write_sample_bag(bag, "sqlite3", 250)                       # 200 committed, 50 in the open transaction
    (bag / "metadata.yaml").unlink()
    shutil.copytree(bag, tmp_path / "copy")               # the files as a killed process leaves them
    r = subprocess.run([executable("ehs_record", "bag_repair"), str(tmp_path / "copy")], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    samples = _bag_samples(tmp_path / "copy")
    assert samples == list(range(200))
    assert _metadata_count(tmp_path / "copy") == 200


def test_bag_repair_of_something_that_is_not_a_bag_is_exit_2(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "x.mcap").write_bytes(b"not an mcap file")
    r = subprocess.run([executable("ehs_record", "bag_repair"), str(tmp_path / "x")], capture_output=True, text=True)
    assert r.returncode == 2 and "x" in r.stderr and "Traceback" not in r.stderr


def test_ros2_bag_info_reads_a_killed_bag(ros, tmp_path):
    """With the stock rosbag2 (on a bench PC, or tools/roskit here)."""
    if not shutil.which("ros2"):
        pytest.skip("ros2 (rosbag2) is not on PATH: source /opt/ros/jazzy/setup.bash, or build the roskit")
    bag = tmp_path / "bag"
    rec = _recorder(bag, "mcap", tmp_path / "rec.log")
    pub = Publisher(ros)
    try:
        pub.start()
        assert wait_for(lambda: _metadata_count(bag) > 200, timeout=60)
        os.kill(rec.pid, signal.SIGKILL)
        rec.wait(timeout=30)
    finally:
        pub.close()
    r = subprocess.run(["ros2", "bag", "info", str(bag)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "controller_state" in r.stdout, r.stdout + r.stderr


FULL_DISK_IN_A_CHUNK = r"""
import resource, sys
from pathlib import Path
from ehs_msgs.msg import ControllerState
from rclpy.serialization import serialize_message
from ehs_record import bagio
from ehs_record.bagwriter import BagFull, BagWriter
resource.setrlimit(resource.RLIMIT_FSIZE, (256 * 1024, 256 * 1024))
ts = bagio.typestore()
w = BagWriter(Path(sys.argv[1]), "mcap", period=1e9)          # checkpoints only when asked
w.open()
conn = w.add_connection("/ehs/controller_state", "ehs_msgs/msg/ControllerState", ts)
msg = ControllerState()
for k in range(100):
    msg.sample = k
    w.write(conn, 1_000_000_000 + k, serialize_message(msg))
if sys.argv[2] == "between":
    w.checkpoint()
msg.virtual_names = ["x" * 1000] * 100                        # ~100 kB each: the chunk passes 1 MiB
try:
    for k in range(100, 200):
        msg.sample = k
        w.write(conn, 1_000_000_000 + k, serialize_message(msg))
except BagFull as e:
    print("full:", e, flush=True)
w.close()
"""


@pytest.mark.parametrize("when, kept", [("between", 100), ("first", 0)])
def test_a_disk_that_fills_while_a_chunk_is_written_leaves_the_last_checkpoint(tmp_path, when, kept):
    """The disk fills while the writer flushes a full (1 MiB) chunk between two checkpoints: the file
    goes back to its last checkpoint and stays readable (before, the half-written chunk stayed as the
    file's end: "File end magic is invalid"; seen under load in the recorder test above).  ``first``:
    it fills before the first checkpoint - the file goes back to the empty bag that open() left (before,
    there was no checkpoint to go back to: "File end magic is invalid" in CI, a lockstep recorder whose
    first quarter second of samples did not fit)."""
    import subprocess
    import sys
    bag = tmp_path / "bag"
    r = subprocess.run([sys.executable, "-c", FULL_DISK_IN_A_CHUNK, str(bag), when], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "full:" in r.stdout, r.stdout + r.stderr[-3000:]
    assert _bag_samples(bag) == list(range(kept))
