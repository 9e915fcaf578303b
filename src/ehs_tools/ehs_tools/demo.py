"""The main job: the Ch. 4 slow-trajectory comparison of Table 4-2 in simulation.

    ./ehs demo [--out DIR] [--rt] [--json]

DESMO-BC vs DESO-BC vs SESO-BC, each run as the node graph in lockstep (plant
node, controller node and recorder node as separate processes, as ``ros2 run``
starts them), one rosbag2 bag per run, then the report (``report.md``, CSV,
JSON, plots) computed from the bags.  It is ``./ehs experiment
config/experiments/ch4_slow.yaml``; the commands of every run are checked against
the offline batch loop (exit 1 if any differs).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import experiment

EXPERIMENT = "experiments/ch4_slow.yaml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="report folder (default: runs/ch4_slow-<time>)")
    ap.add_argument("--rt", action="store_true", help="pin plant and controller to one CPU each at SCHED_FIFO 10")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")
    a = ap.parse_args(argv)
    args = [EXPERIMENT] + (["--out", str(a.out)] if a.out else []) + (["--rt"] if a.rt else []) \
        + (["--json"] if a.json else [])
    return experiment.main(args)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
