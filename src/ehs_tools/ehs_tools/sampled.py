"""Why a controller loses accuracy when it is sampled: one change at a time.

    ./ehs sampled SCENARIO... [--rates 2000 5000 10000] [--json] [--report R.json]

For each scenario (a name under config/scenarios or a path) it runs, offline, with ideal sensors:

* ``continuous``  - the design: plant, observer and controller as one ODE (the thesis's tables);
* ``hold``        - only the zero-order hold: the controller sampled at dt and its command held,
  the plant and the observer still integrated together (the observer exact);
* ``explicit``    - the sampled loop with the explicit sampled-data forms (every ``discretization``
  at its first choice, RK4 for the observers), as the ROS graph ran it before docs/sampled.md;
* ``explicit_sub8`` - the same with the observer's RK4 at 8x its sub-steps (is it the observer's
  integration step?);
* ``best``        - the sampled loop as the scenario configures it (the defaults: the best forms);
* ``explicit_<rate>Hz`` - the explicit forms at a faster sample rate (``--rates``), to find the rate at
  which they reach 1.25x the continuous M_e.

It prints M_e (deg, over the scenario's window) and its ratio to the continuous value; docs/sampled.md
reads these runs.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

from ehs_core import jsonio
from ehs_core.files import find_config
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_core.params import ConfigError
from ehs_runtime.runners import run
from ehs_runtime.scenario import Scenario, load_scenario

from .reproduce import explicit_forms

TARGET = 1.25


def with_observer_substeps(scn: Scenario, factor: int) -> Scenario:
    cc = scn.controller
    ps = cc.observer_params
    if not any(f.name == "substeps" for f in dataclasses.fields(ps)):
        return scn
    ps = dataclasses.replace(ps, substeps=ps.substeps * factor)
    return dataclasses.replace(scn, controller=dataclasses.replace(cc, observer_params=ps))


def with_rate(scn: Scenario, hz: float) -> Scenario:
    r = dataclasses.replace(scn.plant.run, dt=1.0 / hz)
    return Scenario(scn.path, dataclasses.replace(scn.plant, run=r), dataclasses.replace(scn.controller, run=r))


def m_e(scn: Scenario, semantics: str) -> float:
    log = run(scn, semantics)
    if not all(math.isfinite(v) for v in log.e):
        return math.nan
    return tracking_metrics(log.t, log.e, *scn.plant.run.window).scaled(RAD2DEG).M_e


def diagnose(name: str, rates=(), out=sys.stderr) -> dict:
    path = find_config(name if name.endswith(".yaml") else f"scenarios/{name}.yaml")
    scn = load_scenario(path)
    expl = explicit_forms(scn)
    runs = [("continuous", scn, "continuous"), ("hold", expl, "hold"), ("explicit", expl, "sampled"),
            ("explicit_sub8", with_observer_substeps(expl, 8), "sampled"), ("best", scn, "sampled")]
    runs += [(f"explicit_{int(hz)}Hz", with_rate(expl, hz), "sampled") for hz in rates]
    row = {"scenario": scn.plant.run.name, "controller": scn.controller.controller_type,
           "observer": scn.controller.observer_type, "dt": scn.plant.run.dt}
    for key, s, sem in runs:
        t0 = time.monotonic()
        try:
            row[key] = m_e(s, sem)
        except ConfigError as e:
            row[key] = math.nan
            row[f"{key}_why"] = str(e)
        print(f"  {row['scenario']}: {key:18s} M_e = {row[key]:.4f} deg ({time.monotonic() - t0:.0f} s)",
              file=out, flush=True)
    c = row["continuous"]
    for key, *_ in runs[1:]:
        row[f"{key}_ratio"] = row[key] / c if c and math.isfinite(c) and math.isfinite(row[key]) else math.nan
    ok = [hz for hz in rates if row.get(f"explicit_{int(hz)}Hz_ratio", math.nan) <= TARGET]
    row["lowest_explicit_rate_within_target"] = min(ok) if ok else None
    return row


def print_rows(rows) -> None:
    keys = [k for k in rows[0] if k in ("continuous", "hold", "explicit", "explicit_sub8", "best")
            or (k.startswith("explicit_") and k.endswith("Hz"))]
    print(f"{'scenario':28s}" + "".join(f"{k:>16s}" for k in keys) + "   (M_e deg; ratio to continuous)")
    for r in rows:
        line = f"{r['scenario']:28s}"
        for k in keys:
            v, q = r.get(k, math.nan), r.get(f"{k}_ratio", math.nan)
            cell = f"{v:.4f}" + (f" ({q:.2f}x)" if k != "continuous" and math.isfinite(q) else "")
            line += f"{cell:>16s}"
        print(line)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs sampled", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--rates", type=float, nargs="*", default=(), help="faster sample rates [Hz] for the explicit forms")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--report", help="write the rows as JSON to this file")
    a = ap.parse_args(argv)
    try:
        rows = [diagnose(s, a.rates) for s in a.scenarios]
    except (ConfigError, FileNotFoundError) as e:
        print(f"ehs sampled: {e}", file=sys.stderr)
        return 2
    if a.report:
        with open(a.report, "w") as f:
            f.write(jsonio.dumps({"target_ratio": TARGET, "rows": rows}, indent=2) + "\n")
    if a.json:
        print(jsonio.dumps({"target_ratio": TARGET, "rows": rows}, indent=2))
    else:
        print_rows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
