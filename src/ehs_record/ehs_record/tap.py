"""Telemetry tap: the real-time loop's telemetry ring -> a bag and/or ROS topics, in its own process.

    ros2 run ehs_record telemetry_tap --ros-args -p ring:=ehs_rt_12345 -p out:=runs/bag1 [-p publish:=true]

The composed loop (``ehs_rt.telemetry: ring``) starts this process itself; it is a node of its own
so that it can also run by hand.  It reads the shared-memory ring of ehs_runtime.telemetry, encodes
the per-sample messages as the nodes publish them (ehs_record.cdr: the same bytes, written directly) and

* ``out``: writes them to a crash-safe bag (BagWriter: checkpointed MCAP or sqlite3), the sample
  stream complete: every record the loop wrote is in the bag, and gaps are reported by sample number
  (in the log and in the bag's ``ehs.gaps`` custom data) - never silent;
* ``publish``: publishes them on the usual topics (ehs/sensor_state, ehs/command,
  ehs/controller_state, ehs/estimate/<observer>, ehs/truth, ehs/joint_states; every
  ``publish_every``-th sample) for live plots and for ``ros2 bag record -a``, whose DDS cost then
  falls on this process, not on the loop.

It ends when the loop closes the ring (after draining it), or when the loop's process has gone
(kill -9: it drains what is there and closes the bag), or on SIGINT/SIGTERM.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from rclpy.node import Node

from ehs_core.params import ConfigError, ParamSet, from_mapping, pfield, specs
from ehs_ros import convert, topics
from ehs_ros.node import EhsNode
from ehs_ros.param_binder import ParamBinder
from ehs_ros.runner import run
from ehs_runtime.telemetry import FIXED, H_HEAD, RingError, TelemetryRing

from . import bagio
from .bagwriter import BagFull, BagWriter

@dataclass(frozen=True)
class TapParams(ParamSet):
    ring: str = pfield("", doc="name of the loop's shared-memory telemetry ring", runtime=False)
    out: str = pfield("", doc="bag directory to write ('' = no bag); must not exist yet", runtime=False)
    storage: str = pfield("mcap", doc="rosbag2 storage plug-in", choices=("mcap", "sqlite3"), runtime=False)
    publish: bool = pfield(False, doc="also publish the per-sample topics (live tools, ros2 bag record)",
                           runtime=False)
    publish_every: int = pfield(1, doc="publish every N-th sample (the bag always gets every sample)", lo=1,
                                hi=100000, runtime=False)
    joint_state_every: int = pfield(1, doc="JointState every N samples in the bag and on the topic (0 = never)",
                                    lo=0, hi=100000, runtime=False)
    scenario: str = pfield("", doc="scenario file stored in the bag's custom_data", runtime=False)
    label: str = pfield("", doc="label of the run in reports (default: the bag's folder name)", runtime=False)
    wait_for_readers: float = pfield(0.0, doc="publish: hold the stream (the ring buffers it) until every published "
                                     "topic has a reader, at most this long (for ros2 bag record -a, which "
                                     "subscribes only once it has discovered the topics)", unit="s", lo=0.0,
                                     hi=60.0, runtime=False)
    batch: int = pfield(20, doc="publish: also ehs/loop_batch (ehs_msgs/LoopBatch) with this many samples per "
                        "message, every sample (20: 50 messages/s, what a recorder with a short history keeps "
                        "complete; 0 = none)", lo=0, hi=1000, runtime=False)
    pace: int = pfield(8, doc="publish: at most this many records per 2-ms drain (4 kHz: a backlog is caught up "
                       "at 4x real time, never in one burst; 0 = no limit)", lo=0, hi=1 << 22, runtime=False)
    attach_timeout: float = pfield(10.0, doc="wait this long for the ring to appear", unit="s", lo=0.0, hi=600.0,
                                   runtime=False)

    def validate(self):
        if not self.ring:
            raise ConfigError("ring", "the name of the loop's telemetry ring (ehs_rt prints it)")
        if not self.out and not self.publish:
            raise ConfigError("out", "nothing to do: give out (a bag) and/or publish: true")


_BATCH_TOPIC = frozenset((topics.LOOP_BATCH,))


class TapNode(EhsNode, Node):
    POLL = 0.002

    def __init__(self, name: str = "ehs_tap"):
        super().__init__(name)
        self.binder = ParamBinder(self, lambda d: from_mapping(TapParams, d, ""), lambda c: specs(TapParams, "", c))
        cfg = self.cfg = self.binder.config
        t_end = time.monotonic() + cfg.attach_timeout
        while True:
            try:
                self.ring = TelemetryRing.attach(cfg.ring)
                break
            except RingError as e:
                if time.monotonic() > t_end:
                    raise ConfigError("ring", str(e)) from None
                time.sleep(0.05)
        while not self.ring.has_meta:                        # the loop writes the names at its first tick
            if self.ring.closed or not self.ring.producer_alive():
                raise ConfigError("ring", f"the loop of ring '{cfg.ring}' ended before its first tick")
            time.sleep(0.01)
        self.meta = self.ring.read_meta()
        self.mode = self.meta["mode"]
        self.gaps = bagio.Gaps()
        self.lost = 0
        self.count = 0
        self.writer = None
        self.conns: dict = {}
        self.pubs: dict = {}
        self.est_topic = f"{topics.ESTIMATE}/{self.meta['observer']}"
        from .cdr import RecordEncoder
        self.enc = RecordEncoder(self.meta, self.ring.layout, convert.MODES[self.mode])
        self._i_reason, self._i_stamp = FIXED.index("reason"), FIXED.index("stamp")
        from ehs_msgs.msg import ActuatorCommand, ControllerState, PlantTruth, SensorState, StateEstimate
        from sensor_msgs.msg import JointState
        types = {topics.SENSOR_STATE: SensorState, topics.COMMAND: ActuatorCommand,
                 topics.CONTROLLER_STATE: ControllerState, self.est_topic: StateEstimate,
                 topics.JOINT_STATES: JointState}
        if self.meta.get("truth"):
            types[topics.TRUTH] = PlantTruth
        if cfg.out:
            path = Path(cfg.out)
            if path.exists():
                raise ConfigError("out", f"{path} exists already; rosbag2 bags are never overwritten")
            self.writer = BagWriter(path, cfg.storage)
            self._metadata(path)
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                self.writer.open()
            except OSError as e:
                raise ConfigError("out", f"cannot create the bag {path}: {e.strerror or e}") from None
            ts = bagio.typestore()
            for topic, cls in types.items():
                msgtype = bagio.ESTIMATE_TYPE if topic == self.est_topic else bagio.TOPICS[topic]
                self.conns[topic] = self.writer.add_connection("/" + topic, msgtype, typestore=ts)
        if cfg.publish:
            for topic, cls in types.items():
                self.pubs[topic] = self.create_publisher(cls, topic, topics.TELEMETRY)
        self._batch: list = []
        self.batches = 0
        if cfg.publish and cfg.batch:
            from ehs_msgs.msg import LoopBatch
            self.pubs[topics.LOOP_BATCH] = self.create_publisher(LoopBatch, topics.LOOP_BATCH, topics.TELEMETRY)
        self._hold_until = 0.0 if cfg.publish and cfg.wait_for_readers > 0 else None
        self._readers_at = -10 ** 9
        self._live: set = set()
        self._timer = self.create_timer(self.POLL, self._drain)
        self.get_logger().info(f"tap on ring {cfg.ring}: {self.meta['controller']} / {self.meta['observer']}"
                               + (f", recording to {cfg.out} ({cfg.storage})" if cfg.out else "")
                               + (f", publishing every {cfg.publish_every}" if cfg.publish else ""))

    def _metadata(self, path: Path) -> None:
        w, cfg = self.writer, self.cfg
        for k, v in bagio.run_custom_data(cfg.label or path.name, "ehs_record/tap (the real-time loop's telemetry "
                                          "ring)", cfg.scenario).items():
            w.set_custom_data(k, v)
        w.set_custom_data("ehs.run", json.dumps({k: self.meta[k] for k in ("run", "dt", "mode", "controller",
                                                                            "observer")}))

    # ------------------------------------------------------------------ per record
    def _encoded(self, rec):
        """(topic, CDR bytes) of one record: the messages the nodes publish (ehs_record.cdr)."""
        enc = self.enc
        reason = self._reason(rec)
        out = [(topics.SENSOR_STATE, enc.sensor(rec)), (topics.COMMAND, enc.command(rec, reason)),
               (topics.CONTROLLER_STATE, enc.controller_state(rec, reason)), (self.est_topic, enc.estimate(rec))]
        tr = enc.truth(rec)
        if tr is not None:
            out.append((topics.TRUTH, tr))
        jse = self.cfg.joint_state_every
        if jse and int(rec[0]) % jse == 0:
            out.append((topics.JOINT_STATES, enc.joint_state(rec)))
        return out

    def _reason(self, rec) -> bytes:
        """The record's fault reason as UTF-8 (b"" for none)."""
        i = int(rec[self._i_reason])
        return self.ring.string(i).encode() if i else b""

    def _batched(self, rec, k: int) -> None:
        """Collect the record for ehs/loop_batch; publish a full batch."""
        self._batch.append((rec, self._reason(rec)))
        if len(self._batch) >= self.cfg.batch:
            self._flush_batch(k)

    def _flush_batch(self, k: int) -> None:
        if self._batch and topics.LOOP_BATCH in self._readers(k):
            self.pubs[topics.LOOP_BATCH].publish(self.enc.batch([r for r, _ in self._batch],
                                                                [x for _, x in self._batch]))
            self.batches += 1
        self._batch = []

    def _process(self, recs) -> bool:
        """Write / publish the records; False once the bag has failed."""
        writer, conns = self.writer, self.conns
        every = self.cfg.publish_every
        i_stamp = self._i_stamp
        batching = topics.LOOP_BATCH in self.pubs
        for rec in recs:
            k = int(rec[0])
            self.gaps.see(k)
            self.count += 1
            if batching:
                self._batched(rec, k)
            live = self.pubs and k % every == 0 and (self._readers(k) - _BATCH_TOPIC)
            if writer is None and not live:
                continue                                  # nobody to hand it to: not even encoded
            msgs = self._encoded(rec)
            if writer is not None:
                ns = int(round(rec[i_stamp] * 1e9))
                try:
                    for topic, raw in msgs:
                        writer.write(conns[topic], ns, raw)
                except BagFull as e:
                    self._failed(e)
                    return False
            if live:
                for topic, raw in msgs:
                    if topic in live:
                        self.pubs[topic].publish(raw)     # rclpy publishes serialized bytes as they are
        return True

    def _readers(self, k: int) -> set:
        """The published topics with a matched reader (re-counted every 100 samples: a DDS query)."""
        if k - self._readers_at >= 100 or k < self._readers_at:
            self._readers_at = k
            self._live = {t for t, p in self.pubs.items() if p.get_subscription_count()}
        return self._live

    def _read_all(self) -> int:
        n = 0
        if self.pubs and self.cfg.pace:
            # publishing: at most `pace` records per drain (2 ms), so that a backlog reaches the readers at
            # pace x 500 Hz rather than in one burst, which would overflow a short reader history
            # (ros2 bag record subscribes with depth 10); the ring holds what waits
            recs, lost = self.ring.read(self.cfg.pace)
            self.lost += lost
            return len(recs) if self._process(recs) else -1
        while True:
            recs, lost = self.ring.read(2048)
            self.lost += lost
            n += len(recs)
            if not self._process(recs):
                return -1
            if len(recs) < 2048:
                return n

    def _drain(self) -> None:
        if self.done:
            return
        ring = self.ring
        if self._hold_until is not None:
            now = time.monotonic()
            if self._hold_until == 0.0:
                self._hold_until = now + self.cfg.wait_for_readers
            # the ring keeps its records after the loop has closed it (or died): a short run that is
            # over before the readers match is still held for them (it ended the hold at once)
            if now < self._hold_until and not all(p.get_subscription_count() for p in self.pubs.values()):
                return
            self.get_logger().info("readers matched: " + ", ".join(
                f"{t} {p.get_subscription_count()}" for t, p in self.pubs.items()))
            self._hold_until = None
        ended = ring.closed or not ring.producer_alive()     # read before draining: nothing comes after
        if self._read_all() < 0:
            return
        if self.writer is not None and self.writer.due():
            try:
                self.writer.checkpoint()
            except BagFull as e:
                self._failed(e)
                return
        if ended and ring.head >= ring.header(H_HEAD):     # and every record taken (pacing may leave some)
            if self._batch:
                self._flush_batch(self.gaps.next)        # the last, shorter batch
            why = "closed by the loop" if ring.closed else "the loop's process is gone"
            self.get_logger().info(f"ring {self.cfg.ring} {why}; {self.count} samples")
            self.done = True

    def _failed(self, e: BagFull) -> None:
        if not self.done:
            self.get_logger().error(f"{e}: recording stopped; the bag holds everything up to its last checkpoint")
            self.exit_code = 1
            self.done = True

    def summary(self) -> dict:
        return {"samples": self.count, "first_missing": self.gaps.ranges[:1], "missing": self.gaps.missing(),
                "gaps": self.gaps.ranges, "lost_in_ring": self.lost, "batches": self.batches}

    def on_exit(self) -> None:
        s = self.summary()
        if self.gaps.ranges:
            self.get_logger().warn(f"samples missing from the stream ({s['missing']}): {self.gaps.text()} "
                                   f"(overwritten in the ring before they were read: {self.lost})")
        if self.writer is not None:
            self.writer.set_custom_data("ehs.samples", str(self.count))
            self.writer.set_custom_data("ehs.gaps", json.dumps(self.gaps.ranges))
            try:
                self.writer.close()
            except BagFull as e:
                self._failed(e)
            self.get_logger().info(f"bag closed: {self.cfg.out} ({self.count} samples"
                                   + (f", {s['missing']} missing: {self.gaps.text()}" if self.gaps.ranges else
                                      ", none missing") + ")")
        if self.pubs:
            from rclpy.duration import Duration
            for pub in self.pubs.values():          # let the recorders take the last messages before we go
                pub.wait_for_all_acked(Duration(seconds=5.0))
            if topics.LOOP_BATCH in self.pubs:
                self.get_logger().info(f"published {self.batches} batches of {self.cfg.batch} on {topics.LOOP_BATCH}")
        self.ring.release()


def main(args=None):
    raise SystemExit(run(TapNode, "ehs_tap", args))


if __name__ == "__main__":
    main()
