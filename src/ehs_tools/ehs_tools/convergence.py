"""Convergence check of the plant integration step.

    ./ehs convergence SCENARIO.yaml [--substeps 1 2 4 8 16 32] [--semantics continuous|sampled]
                                    [--duration S] [--json] [--pypy]

Runs the scenario offline with each number of RK4 sub-steps per sample (in the
continuous semantics: of the one ODE of plant, observer and controller) and prints
M_e, mu_e, sigma_e over the steady-state window, with the relative change of M_e
against the next finer step.  A setting is converged when halving the step
changes M_e by less than the tolerance (default 5 %, the criterion of issue 4).
``--pypy`` runs it under PyPy (same source and numbers; not for the Ch. 5 NN scenarios, whose
numpy vectors are slower there - see ehs_tools.reproduce).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys

from ehs_core import jsonio
from ehs_core.files import find_config
from ehs_runtime.scenario import Scenario, load_scenario, shortened
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_core.params import ConfigError
from ehs_runtime.runners import run


def check(path: str, substeps=(1, 2, 4, 8, 16, 32), semantics: str | None = None,
          duration: float | None = None) -> list[dict]:
    scn = load_scenario(path)
    if duration:
        scn = shortened(scn, duration)
    rows = []
    for n in substeps:
        pl = dataclasses.replace(scn.plant, plant=dataclasses.replace(scn.plant.plant, substeps=n))
        log = run(Scenario(scn.path, pl, scn.controller), semantics)
        ok = all(math.isfinite(v) for v in log.e)
        m = tracking_metrics(log.t, log.e, *scn.plant.run.window).scaled(RAD2DEG) if ok else None
        rows.append({"substeps": n, "h_us": scn.plant.run.dt / n * 1e6, "finite": ok,
                     "M_e": m.M_e if m else math.nan, "mu_e": m.mu_e if m else math.nan,
                     "sigma_e": m.sigma_e if m else math.nan})
    for a, b in zip(rows, rows[1:]):
        a["dM_e_vs_half_step"] = abs(a["M_e"] - b["M_e"]) / b["M_e"] if b["M_e"] else math.nan
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs convergence", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--substeps", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
    ap.add_argument("--tol", type=float, default=0.05)
    ap.add_argument("--semantics", choices=("continuous", "sampled"), default=None,
                    help="default: the scenario's run.semantics")
    ap.add_argument("--duration", type=float, default=None, help="shorten the run to S seconds (window: 2nd half)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--pypy", action="store_true", help="run under PyPy (not the NN scenarios)")
    a = ap.parse_args(argv)
    if a.pypy:
        try:
            nn = load_scenario(str(find_config(a.scenario))).controller.observer_type == "nndob"
        except ConfigError as e:
            print(f"ehs convergence: {e}", file=sys.stderr)
            return 2
        if nn:
            print("ehs convergence --pypy: the NN-DOB's numpy vectors are slower under PyPy: running on CPython",
                  file=sys.stderr)
        else:
            from . import pypy
            return pypy.run_module("ehs_tools.convergence", argv if argv is not None else sys.argv[1:],
                                   "ehs convergence")
    try:
        rows = check(str(find_config(a.scenario)), a.substeps, a.semantics, a.duration)
    except ConfigError as e:
        print(f"ehs convergence: {e}", file=sys.stderr)
        return 2
    if a.json:
        print(jsonio.dumps(rows, indent=2))
        return 0
    print(f"{'substeps':>8s} {'h [us]':>8s} {'M_e [deg]':>12s} {'mu_e [deg]':>12s} {'sigma_e [deg]':>14s} "
          f"{'dM_e vs h/2':>12s}")
    for r in rows:
        d = r.get("dM_e_vs_half_step")
        mark = "" if d is None else (" converged" if d < a.tol else "")
        print(f"{r['substeps']:8d} {r['h_us']:8.1f} {r['M_e']:12.6f} {r['mu_e']:12.6f} {r['sigma_e']:14.6f} "
              f"{'' if d is None else f'{100 * d:11.4f}%'}{mark}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
