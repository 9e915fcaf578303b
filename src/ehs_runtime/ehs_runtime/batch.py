"""Offline batch: scenarios run back to back with plain function calls (no ROS, no clock).

    python -m ehs_runtime.batch [--json] [--duration S] SCENARIO.yaml ...
    ./ehs batch [--pypy] [--json] [--duration S] SCENARIO.yaml ...

Each scenario runs in its own semantics (:func:`ehs_runtime.runners.run`); the tracking
metrics (3.41)-(3.43) are taken in its steady-state window.  Each row carries a digest of
the command and error columns, so that two interpreters can be shown to compute the same
numbers.

This module needs only numpy and PyYAML (and the installed algorithm plug-ins, found through
their entry points), so it also runs under PyPy: the same source, JIT-compiled.  The results are
bit-identical to CPython's (tests/test_batch.py): both evaluate the same IEEE double
operations in the same order and call the same libm.  ``./ehs batch --pypy`` and ``./ehs
bench`` use the PyPy environment that ``./ehs setup`` makes where pypy3 is installed.

The throughput of a batch is total samples / total wall time, JIT warm-up included; the
first run of a fresh PyPy process is reported on its own (``first_steps_per_s``).
"""
from __future__ import annotations

import argparse
import hashlib
import math
import platform
import struct
import sys
import time

from ehs_core.files import find_config
from ehs_core.jsonio import dumps
from ehs_core.metrics import RAD2DEG, WindowError, tracking_metrics
from ehs_core.params import ConfigError

from .scenario import load_scenario, shortened


def digest(log) -> str:
    """sha256 (first 16 hex digits) of the command and error columns, as IEEE doubles."""
    h = hashlib.sha256()
    for col in (log.u, log.e):
        h.update(struct.pack(f"<{len(col)}d", *col))
    return h.hexdigest()[:16]


def interpreter() -> str:
    return f"{platform.python_implementation()} {platform.python_version()}"


def run_one(path: str, duration: float | None = None, semantics: str | None = None) -> dict:
    from .runners import run
    scn = load_scenario(str(find_config(path)))
    if duration:
        scn = shortened(scn, duration)
    t0 = time.perf_counter()
    log = run(scn, semantics)
    wall = time.perf_counter() - t0
    r = scn.plant.run
    try:
        m = tracking_metrics(log.t, log.e, r.window_t0, r.window_t1).scaled(RAD2DEG)
        met = {"M_e_deg": m.M_e, "mu_e_deg": m.mu_e, "sigma_e_deg": m.sigma_e}
    except WindowError:
        met = {"M_e_deg": math.nan, "mu_e_deg": math.nan, "sigma_e_deg": math.nan}
    return {"scenario": r.name, "semantics": semantics or r.semantics, "samples": len(log.t),
            "plant_substeps": scn.plant.plant.substeps, "seconds": wall, "steps_per_s": len(log.t) / wall,
            **met, "digest": digest(log)}


def run_batch(paths, duration: float | None = None, semantics: str | None = None, repeat: int = 1) -> dict:
    """Run every scenario ``repeat`` times in this process; rows in order, plus the totals."""
    rows = []
    t0 = time.perf_counter()
    for _ in range(repeat):
        for p in paths:
            rows.append(run_one(p, duration, semantics))
    wall = time.perf_counter() - t0
    steps = sum(r["samples"] for r in rows)
    return {"interpreter": interpreter(), "runs": rows, "samples": steps, "seconds": wall,
            "steps_per_s": steps / wall if wall > 0 else math.nan,
            "first_steps_per_s": rows[0]["steps_per_s"] if rows else math.nan}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs batch", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+", help="scenario files (config/scenarios/...)")
    ap.add_argument("--duration", type=float, default=None, help="cut every run to S seconds")
    ap.add_argument("--semantics", choices=("sampled", "continuous"), default=None)
    ap.add_argument("--repeat", type=int, default=1, help="run the list this many times")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        res = run_batch(a.scenarios, a.duration, a.semantics, a.repeat)
    except ConfigError as e:
        print(f"ehs batch: configuration error: {e}", file=sys.stderr)
        return 2
    if a.json:
        print(dumps(res, indent=2))
        return 0
    print(f"offline batch on {res['interpreter']}:")
    for r in res["runs"]:
        print(f"  {r['scenario']:24s} {r['samples']:7d} samples {r['seconds']:7.2f} s {r['steps_per_s']:9.0f} steps/s"
              f"   M_e {r['M_e_deg']:.4f} deg   digest {r['digest']}")
    print(f"  total {res['samples']} samples in {res['seconds']:.2f} s: {res['steps_per_s']:.0f} steps/s "
          f"(first run {res['first_steps_per_s']:.0f} steps/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
