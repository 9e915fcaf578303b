"""Give a bag the run's own time: ``./ehs bag-retime BAG OUT`` (``ros2 run ehs_record bag_retime``).

    ./ehs bag-retime runs/desmo_1 runs/desmo_1_sim [--storage mcap|sqlite3]

A lockstep run goes as fast as the graph allows (thousands of samples per second), and a recorder
stamps each message on arrival, so ``ros2 bag play`` of its bag replays the run that fast.  This
writes a copy whose message times are the samples' own: a per-sample message (SensorState,
ActuatorCommand, ControllerState, PlantTruth, StateEstimate) takes its header stamp (sim time in
lockstep, t = k dt), ``/clock`` its clock value, and every other message the last sample time
before it (0 before sample 0) - what ``ros2 bag record --use-sim-time`` would have stamped.  Then
``ros2 bag play OUT`` replays one simulated second per second, with the recorded ``/clock``.
Topics, types, QoS profiles and custom data are kept; messages are copied byte for byte.  (The
ehs recorder writes such times itself with ``timestamps:=sample``; the launch file uses it in
lockstep.)
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import bagio


def retime(src: Path, dst: Path, storage: str = "mcap") -> dict:
    from rosbags.rosbag2 import Reader

    from ehs_ros.wire import stamp_of

    from .bagwriter import BagWriter
    if dst.exists():
        raise bagio.BagError(f"{dst} exists already; bags are never overwritten")
    if not (src / "metadata.yaml").is_file():
        raise bagio.BagError(f"{src}: not a rosbag2 bag (no metadata.yaml)")
    ts = bagio.typestore()
    t_last, count = 0, 0
    w = BagWriter(dst, storage)            # rosbag2 metadata 8, ros_distro jazzy, the QoS profiles
    for k, v in bagio.custom_data(src).items():
        w.set_custom_data(k, v)
    w.open()
    try:
        with Reader(src) as r:
            conns = {c.id: w.add_connection(c.topic, c.msgtype, ts,
                                            list(getattr(c.ext, "offered_qos_profiles", []) or []))
                     for c in r.connections}
            for c, _t, raw in r.messages():
                if c.msgtype in bagio.PER_SAMPLE_TYPES:
                    t_last = int(round(stamp_of(raw) * 1e9))
                elif c.msgtype == "rosgraph_msgs/msg/Clock":
                    m = ts.deserialize_cdr(raw, c.msgtype)
                    t_last = int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)
                w.write(conns[c.id], t_last, raw)
                count += 1
    finally:
        w.close()
    return {"bag": str(dst), "messages": count, "duration_s": t_last * 1e-9}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs bag-retime", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("out", type=Path, help="the new bag (must not exist)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    a = ap.parse_args(argv)
    try:
        res = retime(a.bag, a.out, a.storage)
    except bagio.BagError as e:
        print(f"ehs bag-retime: {e}", file=sys.stderr)
        return 2
    print(f"{res['bag']}: {res['messages']} messages on sample time, {res['duration_s']:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
