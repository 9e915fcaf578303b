"""rosbag2 bags of ehs runs, through the rosbags library (no rosbag2 needed).

* :func:`typestore` - the Jazzy message types plus ehs_msgs, parsed from the
  installed ``.msg`` files (the same definitions rosidl built), so that bags carry
  the full message definitions and open in ``ros2 bag info/play`` on a Jazzy PC.
* :func:`read_run` - one bag as columns (:class:`BagRun`), for ``./ehs compare``;
  works on any bag holding our topics, recorded here, by ``ros2 bag record`` or on
  the bench (then without ground truth).

Bags are written by :mod:`ehs_bringup.recorder_node` as rosbag2 metadata version 8,
the older of the two versions rosbags writes (a rosbag2 reader reads every version
up to its own), MCAP by default, sqlite3 selectable.
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

TOPICS = {  # topic -> message type (the estimates are ehs/estimate/<label>)
    "ehs/sensor_state": "ehs_msgs/msg/SensorState",
    "ehs/command": "ehs_msgs/msg/ActuatorCommand",
    "ehs/controller_state": "ehs_msgs/msg/ControllerState",
    "ehs/truth": "ehs_msgs/msg/PlantTruth",
    "ehs/joint_states": "sensor_msgs/msg/JointState",
    "ehs/loop_batch": "ehs_msgs/msg/LoopBatch",
    "ehs/run_done": "std_msgs/msg/UInt64",
    "ehs/actuator_status": "ehs_msgs/msg/ActuatorStatus",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}
ESTIMATE_PREFIX = "ehs/estimate/"
ESTIMATE_TYPE = "ehs_msgs/msg/StateEstimate"
BAG_VERSION = 8


def rel(topic: str) -> str:
    """Topic name without the leading slash (bags store absolute names)."""
    return topic.lstrip("/")


REL_TOPICS = {rel(t) for t in TOPICS}


def scenario_parameters(scn) -> dict:
    """Every resolved parameter of a scenario as plain JSON values (dataclasses, recursively)."""
    import dataclasses

    def conv(v):
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {str(k): conv(x) for k, x in v.items()}
        if isinstance(v, (str, int, bool)) or v is None:
            return v
        if isinstance(v, float):
            return v if math.isfinite(v) else str(v)
        return str(v)
    return {"plant": conv(scn.plant), "controller": conv(scn.controller)}


class BagError(Exception):
    """A bag cannot be read or does not hold an ehs run."""


def msg_dir() -> Path:
    """The directory of ehs_msgs' .msg files: the install space first, then the source tree."""
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        d = Path(prefix) / "share" / "ehs_msgs" / "msg"
        if d.is_dir():
            return d
    for root in (os.environ.get("EHS_ROOT"), Path(__file__).resolve().parents[3]):
        if root:
            d = Path(root) / "src" / "ehs_msgs" / "msg"
            if d.is_dir():
                return d
    raise BagError("cannot find the ehs_msgs message definitions (is the workspace built and sourced?)")


@lru_cache(maxsize=1)
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"ehs_msgs/msg/{f.stem}"))
    ts.register(types)
    return ts


def storage_plugin(name: str):
    from rosbags.rosbag2 import StoragePlugin
    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
    if name not in plugins:
        raise BagError(f"unknown bag storage '{name}'; valid: {', '.join(plugins)}")
    return plugins[name]


# --------------------------------------------------------------------------- reading
@dataclass
class Series:
    """One topic as columns, indexed by sample."""
    k: list = field(default_factory=list)
    t: list = field(default_factory=list)


@dataclass
class BagRun:
    path: str
    label: str
    metadata: dict
    t: list                      # sample time k dt [s] (sample 0 at t = 0, whatever the bag missed)
    k: list
    r: list                      # reference x1d
    e_meas: list                 # tracking error from the measured angle
    u: list
    u_raw: list
    saturated: list
    safe: list
    controller: str
    truth: dict | None           # k -> (x1, x2, d1, d2) when the bag has ground truth
    estimates: dict              # label -> {k: (x2_hat, d1_hat, d2_hat)}
    sensors: dict                # k -> (angle, p1, p2)
    topics: dict                 # topic -> message count
    dt: float = 0.0              # the sample period [s] (sample_period)
    command_modes: tuple = ()    # ehs_msgs/ActuatorCommand modes seen on ehs/command (0 valve V, 1 pump rad/s)
    safe_reasons: dict = field(default_factory=dict)   # why the controller was safe -> its samples

    def error(self):
        """Tracking error per controller sample: true angle when the bag has truth, else measured."""
        if self.truth:
            return [self.truth[k][0] - r if k in self.truth else e for k, r, e in zip(self.k, self.r, self.e_meas)]
        return list(self.e_meas)


def bag_qos(profile):
    """An rclpy QoSProfile (a publisher's, from get_publishers_info_by_topic) as rosbag2 stores it in
    a bag's ``offered_qos_profiles`` (rosbags.interfaces.Qos; the policies' numbers are rmw's)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def t(d):
        ns = int(d.nanoseconds)
        return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)), deadline=t(profile.deadline),
               lifespan=t(profile.lifespan), liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=t(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def sample_period(meta: dict, ks: list, stamps) -> float:
    """The run's sample period [s]: the scenario's ``run.dt`` where the bag stores it (ehs bags),
    else from the samples' own numbers and stamps (a stock ``ros2 bag record`` bag): the mean
    period between the first and the last sample, which is dt exactly in lockstep (stamp = k dt)
    and, in real time (wall-clock stamps), is snapped to a whole rate in Hz when within 0.5 %.
    Time in a bag is sample k at t = k dt, never "from the first recorded message"."""
    p = meta.get("ehs.parameters")
    if isinstance(p, dict):
        dt = p.get("controller", {}).get("run", {}).get("dt")
        if isinstance(dt, (int, float)) and dt > 0:
            return float(dt)
    if len(ks) < 2 or ks[-1] == ks[0]:
        raise BagError("one sample only: the sample period cannot be told (and the bag stores no run.dt)")
    dt = (stamps[-1] - stamps[0]) / (ks[-1] - ks[0])
    if not dt > 0:
        raise BagError(f"the samples' stamps do not advance ({stamps[0]:.9f} .. {stamps[-1]:.9f} s)")
    rate = round(1.0 / dt)
    if rate >= 1 and abs(rate * dt - 1.0) < 0.005:
        dt = 1.0 / rate
    return dt


def _stamp(h) -> float:
    return h.stamp.sec + 1e-9 * h.stamp.nanosec


def custom_data(p: Path) -> dict:
    """``custom_data`` of the bag's metadata.yaml (where the recorder puts the scenario)."""
    import yaml
    try:
        info = yaml.safe_load((p / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception:  # noqa: BLE001
        return {}
    return dict(info.get("custom_data") or {})


def git_commit(mark_dirty: bool = False) -> str:
    """HEAD of the source tree the project runs from ('' outside a git checkout); with ``mark_dirty``,
    '+dirty' appended when tracked files have uncommitted changes."""
    import subprocess
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=here).stdout.strip()
        dirty = mark_dirty and rev and subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, timeout=5,
            cwd=here).stdout.strip()
    except Exception:  # noqa: BLE001
        return ""
    return f"{rev}+dirty" if dirty else rev


def run_custom_data(label: str, recorded_by: str, scenario: str = "") -> dict:
    """The ``custom_data`` an ehs bag starts with (the recorder's and the tap's): label, writer, time,
    git commit, and the scenario's text and resolved parameters when one is given."""
    import time
    out = {"ehs.label": label, "ehs.recorded_by": recorded_by, "ehs.created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    rev = git_commit()
    if rev:
        out["ehs.git_commit"] = rev
    if scenario:
        from ehs_runtime.scenario import load_scenario
        p = Path(scenario)
        out["ehs.scenario_file"] = str(p)
        out["ehs.scenario_yaml"] = p.read_text()
        out["ehs.parameters"] = json.dumps(scenario_parameters(load_scenario(str(p))))
    return out


class Gaps:
    """The sample numbers missing from a stream due to hold every ``stride``-th sample from ``first``
    on (stride > 1: ehs/truth with truth_every), counted as the samples come (the tap's and the
    recorder's running count) or over a finished list (:func:`gaps`)."""

    def __init__(self, first: int = 0, stride: int = 1):
        self.next = first
        self.stride = stride
        self.ranges: list = []
        self.count = 0

    def see(self, k: int) -> None:
        if k > self.next:
            self.ranges.append((self.next, k - self.stride))
        if k >= self.next:
            self.next = k + self.stride
        self.count += 1

    def upto(self, last: int) -> list:
        """The ranges missing from first .. ``last``: those between the samples seen, and the tail
        after the last one seen."""
        return self.ranges + ([(self.next, last)] if self.next <= last else [])

    def missing(self, last: int | None = None) -> int:
        """Samples missing between those seen (and, with ``last``, after them up to it)."""
        return sum((b - a) // self.stride + 1 for a, b in (self.ranges if last is None else self.upto(last)))

    def text(self) -> str:
        return gaps_text(self.ranges)


def gaps(ks, first: int = 0, last: int | None = None) -> list:
    """The missing sample numbers of the sorted samples ``ks`` (from ``first``, and up to ``last`` when
    given), as (a, b) ranges."""
    g = Gaps(first)
    for k in ks:
        g.see(k)
    return g.ranges if last is None else g.upto(last)


def gaps_text(ranges, limit: int = 20) -> str:
    r = [f"{a}" if a == b else f"{a}-{b}" for a, b in ranges[:limit]]
    return ", ".join(r) + (f" (+{len(ranges) - limit} more)" if len(ranges) > limit else "")


# the streams that carry one message per sample, each with ``uint64 sample`` after its header
PER_SAMPLE_TYPES = {"ehs_msgs/msg/SensorState", "ehs_msgs/msg/ActuatorCommand", "ehs_msgs/msg/ControllerState",
                    "ehs_msgs/msg/PlantTruth", "ehs_msgs/msg/StateEstimate"}


@dataclass
class StreamCheck:
    topic: str
    messages: int
    first: int
    last: int
    gaps: list                   # (a, b) ranges of sample numbers missing from 0..the run's last
    stride: int = 1              # truth_every / joint_state_every style decimation, from the numbers
    missing: int = 0             # samples in gaps (every stride-th)


def bag_messages(p: Path, select) -> tuple:
    """(connections, messages, what the reading found) of the bag ``p``: the connections that
    ``select(connection)`` keeps and an iterable of their (connection, log time, CDR bytes).  The
    rosbags reader (streamed) where it can read the bag; the storage file itself (ehs_record.rawbag)
    where it cannot: a killed recorder's MCAP without its end, an unindexed MCAP (rosbags wants its
    messages in log-time order; the stock recorder writes them in arrival order), a metadata.yaml that
    lists no storage file.  The third item: {"reader": "rosbags" | "storage", "ended": the storage file
    was closed by its writer, "why": the rosbags reader's objection, "topics": every topic of the bag}."""
    from rosbags.rosbag2 import Reader

    from . import rawbag
    why = ""
    reader = None
    try:
        reader = Reader(p)
        reader.open()
        files = list(p.glob("*.mcap")) + list(p.glob("*.db3"))
        if not reader.connections and files:
            why = "its metadata.yaml lists no storage file"
        elif len(files) == 1 and files[0].suffix == ".mcap" and rawbag.mcap_unindexed(files[0]):
            why = "an unindexed MCAP (rosbags reads one only in log-time order)"
    except Exception as e:  # noqa: BLE001 - rosbags raises several types; the storage file may still be read
        why = str(e) or type(e).__name__
    if not why:
        conns = [c for c in reader.connections if select(c)]

        def stream(r=reader):
            try:
                yield from r.messages(connections=conns)
            except Exception as e:  # noqa: BLE001
                raise BagError(f"{p}: cannot read: {e}") from e
            finally:
                r.close()
        return conns, stream(), {"reader": "rosbags", "ended": True, "why": "",
                                 "topics": sorted({c.topic for c in reader.connections})}
    if reader is not None:
        try:
            reader.close()
        except Exception:  # noqa: BLE001 - it never opened
            pass
    try:
        raw = rawbag.read(p)
    except rawbag.RawBagError as e:
        raise BagError(f"{p}: cannot read: {why}; {e}") from None
    except Exception as e:  # noqa: BLE001
        raise BagError(f"{p}: cannot read: {why}; reading the storage file: {e}") from None
    keep = {c for c in raw.conns if select(c)}
    return list(keep), [m for m in raw.messages if m[0] in keep], {
        "reader": "storage", "ended": raw.ended, "why": why, "topics": sorted({c.topic for c in raw.conns}),
        "damage": raw.damage}


def cut_note(conns, run_done_seen: bool, info) -> str:
    """Why the bag ends before its run did, or "": the storage file has no end (its recorder died), or
    the run's end (ehs/run_done, latched at the end of a lockstep run) has a topic in the bag and no
    message."""
    if info.get("damage"):
        return (f"the storage file is damaged ({info['damage']}): the messages before the damage are read "
                f"(./ehs bag-repair cuts the rest)")
    if not info.get("ended", True):
        return ("the recording was cut: its storage file has no end (the recorder died; ./ehs bag-repair "
                "rebuilds it)")
    if any(rel(c.topic) == "ehs/run_done" for c in conns) and not run_done_seen:
        return "the run was cut short: the bag has no ehs/run_done (the recording ended before the run did)"
    return ""


def sample_gaps(path: str | Path, info: dict | None = None) -> tuple:
    """(last sample of the run, {topic: StreamCheck}) of every per-sample stream of a bag (ours or
    ``ros2 bag record``'s), by the samples' own numbers.  The run's last sample is run_done's when
    the bag has it, else the highest sample number of any stream.  A stream published every N-th
    sample (ehs/truth with truth_every N) is checked on its multiples of N (N = the gcd of its
    numbers).  Duplicates (a lockstep resend) count once.  ehs/loop_batch (the real-time loop's
    tap) is one more stream: the samples its batches hold.  ``info`` (a dict, optional) gets what the
    reading found (:func:`bag_messages`) and ``cut``: :func:`cut_note`."""
    from ehs_ros.wire import sample_of
    p = Path(path)
    if not (p / "metadata.yaml").is_file():
        raise BagError(f"{p}: not a rosbag2 bag (no metadata.yaml)")
    seen: dict = {}
    batched: set = set()
    done = None
    ts = None
    conns, msgs, found = bag_messages(
        p, lambda c: c.msgtype in PER_SAMPLE_TYPES or rel(c.topic) in ("ehs/run_done", "ehs/loop_batch"))
    try:
        for c, _t, raw in msgs:
            if c.msgtype in PER_SAMPLE_TYPES:
                seen.setdefault(rel(c.topic), set()).add(sample_of(raw))
                continue
            ts = ts or typestore()
            m = ts.deserialize_cdr(raw, c.msgtype)
            if rel(c.topic) == "ehs/run_done":
                done = int(m.data)
            else:
                batched.update(range(int(m.first_sample), int(m.first_sample) + int(m.count)))
    except BagError:
        raise
    except Exception as e:  # noqa: BLE001 - a message that does not decode
        raise BagError(f"{p}: cannot read: {e}") from e
    if info is not None:
        info.update(found, cut=cut_note(conns, done is not None, found))
    if not seen and not batched:
        raise BagError(f"{p}: no per-sample ehs topic (sensor_state, command, controller_state, ...)")
    if done is None:
        # no run_done (the tap's bag, a stock recording of the real-time loop): the highest sample of the
        # streams that answer a sample; the controller's stop command after the run, numbered last + 1,
        # is not a sample of the run (counted, it made every other stream "miss" one)
        answered = [max(v) for t, v in seen.items() if t != "ehs/command"] + ([max(batched)] if batched else [])
        last = max(answered) if answered else max(seen["ehs/command"])
    else:
        last = done
    out = {}
    for topic, ks in sorted(seen.items()):
        stride = 0
        for k in ks:
            stride = math.gcd(stride, k)
        stride = stride if stride > 1 and len(ks) > 2 else 1
        g = Gaps(0, stride)
        run = sorted(k for k in ks if k <= last)    # the controller's stop command after the run answers last + 1
        for k in run:
            g.see(k)
        due = last - last % stride                  # the run's last multiple of the stride
        out[topic] = StreamCheck(topic, len(run), min(ks), max(ks), g.upto(due), stride, g.missing(due))
    if batched:
        g = Gaps()
        for k in sorted(batched):
            g.see(k)
        out["ehs/loop_batch"] = StreamCheck("ehs/loop_batch", len(batched), min(batched), max(batched),
                                            g.upto(last), 1, g.missing(last))
    return last, out


def read_run(path: str | Path) -> BagRun:
    """Read one bag (a rosbag2 directory) into columns.  A bag cut short says so in its metadata's
    ``ehs.cut`` (:func:`cut_note`)."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if not (p / "metadata.yaml").is_file():
        raise BagError(f"{p}: not a rosbag2 bag (no metadata.yaml)")
    ts = typestore()
    conns, msgs, found = bag_messages(p, lambda c: rel(c.topic) in REL_TOPICS or rel(c.topic).startswith(ESTIMATE_PREFIX))
    try:
        have = {rel(c.topic) for c in conns}
        if "ehs/controller_state" not in have and "ehs/loop_batch" not in have:
            raise BagError(f"{p}: no ehs/controller_state topic: not an ehs run "
                           f"(topics: {', '.join(found['topics']) or 'none'})")
        custom = custom_data(p)
        cs: dict = {}          # k -> (t, r, e1, u, u_raw, saturated, safe)
        truth: dict = {}
        est: dict = {}
        sens: dict = {}
        counts: dict = {}
        batches = []
        controller = None
        modes: set = set()
        reasons: dict = {}
        for c, _t, raw in msgs:
            topic = rel(c.topic)
            counts[topic] = counts.get(topic, 0) + 1
            if topic == "ehs/controller_state":
                m = ts.deserialize_cdr(raw, c.msgtype)
                cs[m.sample] = (_stamp(m.header), m.reference, m.tracking_error, m.command, m.command_raw,
                                bool(m.saturated), bool(m.safe_state))
                controller = controller or m.controller
                if m.safe_state:
                    # the cause without its sample number, so that one latch counts as one reason
                    why = re.sub(r"\bsample \d+", "sample N", m.reason or "(no reason given)")
                    reasons[why] = reasons.get(why, 0) + 1
            elif topic == "ehs/command" and counts[topic] <= 20:
                modes.add(int(ts.deserialize_cdr(raw, c.msgtype).mode))
            elif topic == "ehs/truth":
                m = ts.deserialize_cdr(raw, c.msgtype)
                truth[m.sample] = (m.x1, m.x2, m.d1, m.d2)
            elif topic.startswith(ESTIMATE_PREFIX):
                m = ts.deserialize_cdr(raw, c.msgtype)
                names = list(m.state_names)
                x2 = float(m.states[names.index("x2")]) if "x2" in names else math.nan
                est.setdefault(topic[len(ESTIMATE_PREFIX):], {})[m.sample] = (x2, m.d1, m.d2)
            elif topic == "ehs/sensor_state":
                m = ts.deserialize_cdr(raw, c.msgtype)
                sens[m.sample] = (m.angle, m.p1, m.p2)
            elif topic == "ehs/loop_batch":
                batches.append(ts.deserialize_cdr(raw, c.msgtype))
    except BagError:
        raise
    except Exception as e:  # noqa: BLE001 - a message that does not decode
        raise BagError(f"{p}: cannot read: {e}") from e
    for b in batches:           # every sample the per-sample topics lack (ros2 bag record's drops)
        controller = controller or b.controller
        _from_batch(b, cs, truth, est, sens)
    ks = sorted(cs)
    if not ks:
        raise BagError(f"{p}: ehs/controller_state holds no message")
    label = custom.get("ehs.label") or p.name
    meta = dict(custom)
    cut = cut_note(conns, "ehs/run_done" in counts, found)
    if cut:
        meta["ehs.cut"] = cut
    if "ehs.parameters" in meta:
        try:
            meta["ehs.parameters"] = json.loads(meta["ehs.parameters"])
        except ValueError:
            pass
    cols = list(zip(*(cs[k] for k in ks)))
    dt = sample_period(meta, ks, cols[0])
    return BagRun(
        path=str(p), label=label, metadata=meta, t=[k * dt for k in ks], k=ks, r=list(cols[1]), dt=dt,
        e_meas=list(cols[2]), u=list(cols[3]), u_raw=list(cols[4]), saturated=list(cols[5]), safe=list(cols[6]),
        controller=controller, truth=truth or None, estimates=est, sensors=sens, topics=counts,
        command_modes=tuple(sorted(modes)), safe_reasons=reasons)


def _as_stamp(t: float) -> float:
    """``t`` [s] as a message header carries it (whole nanoseconds) and _stamp reads it back."""
    from ehs_ros.wire import split_ns
    sec, nsec = split_ns(t)
    return sec + 1e-9 * nsec


def _from_batch(b, cs: dict, truth: dict, est: dict, sens: dict) -> None:
    """The samples of one ehs_msgs/LoopBatch into read_run's tables, where they are not already."""
    cols = list(b.columns)
    n = len(cols)
    ix = {c: i for i, c in enumerate(cols)}
    vals = b.values

    def col(row, name, default=math.nan):
        i = ix.get(name)
        return float(row[i]) if i is not None else default
    x2_name = "state.x2" if "state.x2" in ix else None
    e = est.setdefault(b.observer, {}) if b.observer and b.observer != "none" else None
    for i in range(int(b.count)):
        row = vals[i * n:(i + 1) * n]
        k = int(row[ix["k"]])
        if k not in cs:
            cs[k] = (_as_stamp(col(row, "t")), col(row, "r"), col(row, "e1"), col(row, "u"), col(row, "u_raw"),
                     bool(col(row, "saturated", 0.0)), bool(col(row, "safe", 0.0)))
        if k not in sens:
            sens[k] = (col(row, "angle"), col(row, "p1"), col(row, "p2"))
        if e is not None and k not in e:
            e[k] = (col(row, x2_name) if x2_name else math.nan, col(row, "d1"), col(row, "d2"))
        if col(row, "truth", 0.0):
            tk = int(col(row, "truth_k"))
            if tk not in truth:
                truth[tk] = (col(row, "truth.x1"), col(row, "truth.x2"), col(row, "truth.d1"), col(row, "truth.d2"))
