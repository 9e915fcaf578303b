"""Can an EHA parameter set produce the thesis's experiments at all?

    ./ehs feasibility [--param-set table_6_1] [--json]

For each experiment of Ch. 6.3.2 / 7.3.2 (trajectory, load) it prints the speed,
pressure difference and pump speed that the reference needs by inverting
(2.9)-(2.14) (no controller involved) and whether the pump speed limit and the
relief setting allow them.  See docs/eha_parameters.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

from ehs_core.config import load_param_set
from ehs_core.feasibility import EXPERIMENTS, check
from ehs_core.params import ConfigError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs feasibility", description=__doc__.split("\n\n")[0])
    ap.add_argument("--param-set", default="table_6_1", help="named EHA parameter set (config/plants)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        p = load_param_set(a.param_set, "eha")
    except ConfigError as e:
        print(f"ehs feasibility: {e}", file=sys.stderr)
        return 2
    rows = [check(p, tr, m) for tr, m in EXPERIMENTS]
    if a.json:
        print(json.dumps({"param_set": a.param_set, "omega_max": p.omega_max, "P_relief": p.P_relief,
                          "experiments": [dict(dataclasses.asdict(r), ok=r.ok) for r in rows]}, indent=2))
        return 0
    print(f"{a.param_set}: pump limit {p.omega_max:.0f} rad/s, relief {p.P_relief / 1e6:.1f} MPa")
    print(f"{'experiment':<12s}{'load':>6s}{'max v':>10s}{'max dP':>10s}{'pump':>11s}{'rpm':>8s}{'leak':>7s}  ok")
    for r in rows:
        print(f"{r.trajectory:<12s}{r.m_load:5.0f}kg{r.max_speed:9.3f} {r.max_dp / 1e6:8.2f}MPa{r.max_pump_speed:8.0f}r/s"
              f"{r.max_pump_speed * 60 / (2 * math.pi):8.0f}{r.leakage_share:7.2f}  {'yes' if r.ok else 'NO'}")
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
