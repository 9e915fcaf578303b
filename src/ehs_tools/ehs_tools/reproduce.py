"""Reproduce the thesis's simulation tables.

    ./ehs reproduce ch3|ch4|ch5|ch6|ch7 [--semantics continuous|sampled] [--variant explicit|best]
                    [--json] [--pypy]

Each table is printed with the thesis's number, the project's, and the relative
difference.  ``--json`` prints every metric keyed by table, controller and column:
``{"table": {"controller": {"column": {"thesis": x, "project": y, "rel_diff": d}}}}``.
The scenarios are the files under config/scenarios; nothing is tuned here.

In the sampled semantics (the controller at the scenario's dt with a zero-order hold, as on the
bench) every cell also carries the continuous-time value and the value with the explicit
sampled-data forms (``discretization`` = its first choice, e.g. ``rk4``, for every observer and
controller that has the field), so the table shows continuous | sampled-explicit | sampled-best
(the defaults) side by side (docs/sampled.md).  ``--variant explicit|best`` runs only that one
sampled variant and prints the plain cells.

``--pypy`` runs the same source under PyPy (``./ehs setup`` makes the venv): ch4 in 1.8 s
instead of 9.4 s here, the JSON byte-identical.  Not for ch5: its RBF networks are numpy
vectors, which PyPy runs through its C-API emulation - 3x slower (97 s against 32 s, sampled),
and with PyPy's older numpy the sums differ in the last bits; ch5 stays on CPython, with a note.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

from ehs_core.files import find_config
from ehs_runtime.scenario import load_scenario
from ehs_core import jsonio
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_core.params import ConfigError
from ehs_runtime.runners import run as run_semantics

NAN = math.nan
MET = ("M_e", "mu_e", "sigma_e")

# --- what the thesis reports ------------------------------------------------------------------
CH3_PHASES = (("no_disturbance", (10.0, 20.0)), ("mismatched", (30.0, 40.0)), ("mismatched_matched", (50.0, 60.0)))
CH3 = {  # controller: (scenario, {table: {phase: value}})
    "Proposed (DOB-BC)": ("ch3_dob_bc", (0.0045, 0.0093, 0.0521), (0.0030, 0.0048, 0.0331), (0.0014, 0.0030, 0.0151),
                          (16.3231, 1.1843e4)),
    "ESOBC": ("ch3_esobc", (0.0045, 0.0500, 0.2860), (0.0030, 0.0219, 0.1728), (0.0014, 0.0189, 0.1698),
              (NAN, 8.5159e5)),
    "2-ESOBC": ("ch3_2esobc", (0.0045, 0.0123, 0.0895), (0.0030, 0.0065, 0.0584), (0.0014, 0.0038, 0.0254),
                (20.4977, 2.1428e4)),
    "UDEBC": ("ch3_udebc", (0.0057, 0.0236, 0.1572), (0.0038, 0.0131, 0.0997), (0.0018, 0.0068, 0.0469),
              (47.2756, 3.2072e4)),
}
CH4_OPEN = {450: (0.0573, 62.8146, 3.0224e4), 400: (0.0657, 73.5998, 3.4567e4), 350: (0.0778, 88.4152, 4.0516e4)}
CH4_SLOW = {"DESMO-BC": ("ch4_slow_desmo_bc", (0.0864, 0.0578, 0.0255)),
            "DESO-BC": ("ch4_slow_deso_bc", (0.1818, 0.1185, 0.0548)),
            "SESO-BC": ("ch4_slow_seso_bc", (0.4877, 0.3188, 0.1196))}
CH4_FAST = {"DESMO-BC": ("ch4_fast_desmo_bc", 0.1133), "DESO-BC": ("ch4_fast_deso_bc", 0.2223),
            "SESO-BC": ("ch4_fast_seso_bc", 0.6686)}


def _cell(thesis: float, project: float) -> dict:
    rel = (project - thesis) / thesis if thesis and math.isfinite(thesis) and math.isfinite(project) else NAN
    return {"thesis": thesis, "project": project, "rel_diff": rel}


def _scn(name: str):
    return load_scenario(find_config(f"scenarios/{name}.yaml"))


def explicit_forms(scn):
    """``scn`` with every ``discretization`` parameter of its observer and controller at the explicit form
    (the field's first choice): the sampled-data implementation before docs/sampled.md's variants."""
    cc = scn.controller
    over = {}
    for attr in ("observer_params", "controller_params"):
        ps = getattr(cc, attr)
        for f in dataclasses.fields(ps):
            if f.name == "discretization":
                over[attr] = dataclasses.replace(ps, discretization=f.metadata["choices"][0])
    return dataclasses.replace(scn, controller=dataclasses.replace(cc, **over)) if over else scn


def run(scn, sem: str):
    """``sem``: continuous, sampled (the scenario's own, best, sampled-data forms) or explicit."""
    if sem == "explicit":
        return run_semantics(explicit_forms(scn), "sampled")
    return run_semantics(scn, sem)


def _metrics(log, window):
    if not all(math.isfinite(v) for v in log.e):
        return {k: NAN for k in MET}
    m = tracking_metrics(log.t, log.e, *window).scaled(RAD2DEG)
    return {k: getattr(m, k) for k in MET}


def _max_err(est, truth, t=None, t0=0.0):
    vals = [abs(a - b) for i, (a, b) in enumerate(zip(est, truth)) if not math.isnan(a) and (t is None or t[i] >= t0)]
    return max(vals) if vals else NAN


def ch3(sem: str) -> dict:
    out = {"Table 3-2 (M_e, deg)": {}, "Table 3-3 (mu_e, deg)": {}, "Table 3-4 (sigma_e, deg)": {},
           "Table 3-5 (max estimation error)": {}}
    for ctrl, (scn, me, mu, sg, est) in CH3.items():
        log = run(_scn(scn), sem)
        for table, ref, key in (("Table 3-2 (M_e, deg)", me, "M_e"), ("Table 3-3 (mu_e, deg)", mu, "mu_e"),
                                ("Table 3-4 (sigma_e, deg)", sg, "sigma_e")):
            out[table][ctrl] = {ph: _cell(ref[i], _metrics(log, w)[key]) for i, (ph, w) in enumerate(CH3_PHASES)}
        out["Table 3-5 (max estimation error)"][ctrl] = {
            "mismatched [rad/s^2]": _cell(est[0], _max_err(log.est_d1, log.d1)),
            "matched [rad/s^3]": _cell(est[1], _max_err(log.est_d2, log.d2))}
    return out


def ch4(sem: str) -> dict:
    out = {"Fig. 4-2 open-loop ESMO (max estimation errors)": {}, "Table 4-2 (slow, deg)": {},
           "Table 4-3 (fast, M_e from the text, deg)": {}}
    for w, (x2, d1, d2) in CH4_OPEN.items():
        log = run(_scn(f"ch4_openloop_w{w}"), sem)
        out["Fig. 4-2 open-loop ESMO (max estimation errors)"][f"omega = {w}"] = {
            "x2 [rad/s]": _cell(x2, _max_err(log.est_x2, log.x2)),
            "d1 [rad/s^2]": _cell(d1, _max_err(log.est_d1, log.d1)),
            "d2 [rad/s^3]": _cell(d2, _max_err(log.est_d2, log.d2))}
    for ctrl, (scn, ref) in CH4_SLOW.items():
        s = _scn(scn)
        m = _metrics(run(s, sem), s.plant.run.window)
        out["Table 4-2 (slow, deg)"][ctrl] = {k: _cell(ref[i], m[k]) for i, k in enumerate(MET)}
    for ctrl, (scn, ref) in CH4_FAST.items():
        s = _scn(scn)
        m = _metrics(run(s, sem), s.plant.run.window)
        out["Table 4-3 (fast, M_e from the text, deg)"][ctrl] = {"M_e": _cell(ref, m["M_e"])}
    return out


CH5 = {"slow": {"Proposed (NN-DOB SMC)": ("ch5_slow_nnsmc", (0.0148, 0.0097, 0.0038)),
               "RBF-SMC": ("ch5_slow_rbfsmc", (0.0358, 0.0233, 0.0092)),
               "ESO-BC": ("ch5_slow_esobc", (0.0315, 0.0151, 0.0104)),
               "PID": ("ch5_slow_pid", (0.4684, 0.2169, 0.1326))},
       "fast": {"Proposed (NN-DOB SMC)": ("ch5_fast_nnsmc", (NAN, NAN, NAN)),
                "RBF-SMC": ("ch5_fast_rbfsmc", (0.0621, NAN, NAN)),
                "ESO-BC": ("ch5_fast_esobc", (NAN, NAN, NAN)),
                "PID": ("ch5_fast_pid", (0.5364, NAN, NAN))}}


def ch5(sem: str) -> dict:
    """Table 5-3 (slow) and the fast case (Table 5-4 repeats 5-3; the text gives M_e of PID and RBF-SMC)."""
    out = {}
    for case, rows in CH5.items():
        table = "Table 5-3 (slow, deg)" if case == "slow" else "Fast (5.54) (M_e from the text, deg)"
        out[table] = {}
        for ctrl, (scn, ref) in rows.items():
            s = _scn(scn)
            m = _metrics(run(s, sem), s.plant.run.window)
            out[table][ctrl] = {k: _cell(ref[i], m[k]) for i, k in enumerate(MET)}
    return out


# Ch. 6-7 are rig experiments: the targets are orderings and magnitudes (issue 4).  The scenarios
# run on the derived bench set (docs/eha_parameters.md).
CH6 = {"Table 6-2 (slow, 1 kg, deg)": ("a", {"PID": (1.6129, 0.8859, 0.2336), "PIDVFF": (1.3412, 0.5819, 0.1639),
                                            "STW": (1.6223, 0.2721, 0.2625), "ESMOBC": (0.4426, 0.1075, 0.1340)}),
       "Table 6-3 (slow, 21 kg, deg)": ("b", {"PID": (1.8048, 0.9508, 0.3183), "PIDVFF": (1.5000, 0.6471, 0.2392),
                                             "STW": (2.1260, 0.3496, 0.3381), "ESMOBC": (0.6899, 0.1254, 0.0978)}),
       "Table 6-4 (fast, 1 kg, deg)": ("c", {"PID": (3.4388, 1.7721, 0.7923), "PIDVFF": (2.4396, 1.1953, 0.6883),
                                            "STW": (4.6298, 2.6314, 0.4136), "ESMOBC": (1.5766, 0.4831, 0.2977)})}
CH6_SCN = {"PID": "pid", "PIDVFF": "pidvff", "STW": "stw", "ESMOBC": "esmobc"}
# Table 7-3 repeats Table 7-2's numbers; the text gives case 2's M_e (interpretation T-2).
CH7 = {"Table 7-2 (case 1, 10 kg, deg)": ("case1", {"VF-PID": (1.0033, NAN, 0.1329), "SESO-OFRC": (0.9717, NAN, 0.1615),
                                                   "DESO-OFRC": (0.8354, NAN, 0.0960)}),
       "Case 2 (15 kg, M_e from the text, deg)": ("case2", {"VF-PID": (1.2260, NAN, NAN), "SESO-OFRC": (1.1438, NAN, NAN),
                                                           "DESO-OFRC": (1.0134, NAN, NAN)})}
CH7_SCN = {"VF-PID": "vfpid", "SESO-OFRC": "seso_ofrc", "DESO-OFRC": "deso_ofrc"}


def _rig_tables(spec: dict, scenario_of, sem: str) -> dict:
    """Ch. 6-7: {table: {controller: {metric: cell}}} for {table: (case, {controller: thesis triple})}."""
    out = {}
    for table, (case, rows) in spec.items():
        out[table] = {}
        for ctrl, ref in rows.items():
            s = _scn(scenario_of(case, ctrl))
            m = _metrics(run(s, sem), s.plant.run.window)
            out[table][ctrl] = {k: _cell(ref[i], m[k]) for i, k in enumerate(MET)}
    return out


def ch6(sem: str) -> dict:
    return _rig_tables(CH6, lambda case, ctrl: f"ch6{case}_{CH6_SCN[ctrl]}", sem)


def ch7(sem: str) -> dict:
    return _rig_tables(CH7, lambda case, ctrl: f"ch7_{case}_{CH7_SCN[ctrl]}", sem)


CHAPTERS = {"ch3": ch3, "ch4": ch4, "ch5": ch5, "ch6": ch6, "ch7": ch7}


def side_by_side(chapter) -> dict:
    """The sampled cells (best forms) with the continuous and the explicit-sampled values of each."""
    best, expl, cont = chapter("sampled"), chapter("explicit"), chapter("continuous")
    for table, rows in best.items():
        for ctrl, cells in rows.items():
            for col, cell in cells.items():
                cell["continuous"] = cont[table][ctrl][col]["project"]
                cell["explicit"] = expl[table][ctrl][col]["project"]
                c = cell["continuous"]
                cell["ratio_to_continuous"] = (cell["project"] / c if c and math.isfinite(c)
                                               and math.isfinite(cell["project"]) else NAN)
    return best


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "-"
    return f"{v:.4g}" if abs(v) >= 1e3 or abs(v) < 1e-3 else f"{v:.4f}"


def _print_grid(res: dict, legend: str, width: int, cell) -> None:
    """Each table of ``res`` as a text grid: one row per controller, ``cell(x)`` per column."""
    for table, rows in res.items():
        cols = list(next(iter(rows.values())).keys())
        print(f"\n{table}   [{legend}]")
        w = max(len(c) for c in rows) + 2
        print(" " * w + "".join(f"{c:>{width}s}" for c in cols))
        for ctrl, cells in rows.items():
            print(f"{ctrl:<{w}s}" + "".join(f"{cell(cells[c]):>{width}s}" for c in cols))


def print_side_by_side(res: dict) -> None:
    def cell(x):
        r = f"{x['ratio_to_continuous']:.2f}x" if math.isfinite(x["ratio_to_continuous"]) else "-"
        return f"{_fmt(x['continuous'])} | {_fmt(x['explicit'])} | {_fmt(x['project'])} ({r})"
    _print_grid(res, "sampled at the scenario's dt; each cell: continuous | sampled-explicit | sampled-best "
                     "(best / continuous)", 40, cell)


def print_tables(res: dict, sem: str) -> None:
    def cell(x):
        d = f"{100 * x['rel_diff']:+.0f}%" if math.isfinite(x["rel_diff"]) else ""
        return f"{_fmt(x['thesis'])} | {_fmt(x['project'])} ({d})"
    _print_grid(res, f"{sem}; each cell: thesis | project (difference)", 34, cell)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs reproduce", description=__doc__.split("\n\n")[0])
    ap.add_argument("chapter", choices=sorted(CHAPTERS))
    ap.add_argument("--semantics", choices=("continuous", "sampled"), default="continuous")
    ap.add_argument("--variant", choices=("explicit", "best"), default=None,
                    help="sampled semantics: only this variant, plain cells (default: continuous, explicit and "
                         "best side by side)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--pypy", action="store_true", help="run under PyPy (./ehs setup's venv; not ch5)")
    a = ap.parse_args(argv)
    if a.pypy:
        if a.chapter == "ch5":
            print("ehs reproduce --pypy: ch5's RBF networks are numpy vectors, slower under PyPy and not "
                  "bit-identical: running on CPython", file=sys.stderr)
        else:
            from . import pypy
            return pypy.run_module("ehs_tools.reproduce", argv if argv is not None else sys.argv[1:],
                                   "ehs reproduce")
    t0 = time.monotonic()
    try:
        if a.semantics == "continuous" or a.variant:
            res = CHAPTERS[a.chapter]("explicit" if a.variant == "explicit" else a.semantics)
        else:
            res = side_by_side(CHAPTERS[a.chapter])
    except ConfigError as e:
        print(f"ehs reproduce: {e}", file=sys.stderr)
        return 2
    if a.json:
        print(jsonio.dumps({"chapter": a.chapter, "semantics": a.semantics, "tables": res}, indent=2))
    elif a.semantics == "sampled" and not a.variant:
        print_side_by_side(res)
    else:
        print_tables(res, a.semantics)
        print(f"\n({time.monotonic() - t0:.0f} s; scenarios in config/scenarios; readings in docs/reproduction.md)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
