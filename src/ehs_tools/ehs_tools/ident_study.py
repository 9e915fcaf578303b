"""``./ehs ident-study``: the Monte-Carlo acceptance study of ``./ehs identify`` (issue 30).

A lab rig is not the project's test plant.  This study draws test plants independently of the prior
(every identified parameter of the bench set uniformly within +-``spread`` of its value, a drive lag,
a dead band and a load on the drum from their own ranges), runs the shipped identification
experiments on each (``config/experiments/ident_eha.yaml``'s scenarios: the same safe PID, the same
excitation, the same encoder and transmitter models), fits every plant with **one and the same
command line** (``identify:``, parsed by ``./ehs identify``'s own parser and fitted by its own
``fit``), and scores the result against the plant's truth:

- a parameter is a **hit** when the tool says "identified" and the estimate is within its tolerance
  (``tolerances:``); it is a **miss** when the tool says "not identified" (the reason is reported) or
  when it says "identified" and is out of tolerance (the worst kind: reported as such);
- the **coverage** of the 95 % intervals: the share of identified estimates whose interval holds the
  truth;
- **ESMOBC** (Ch. 6.3.2 a-c, the thesis's gains) on the plant, with the identified model against the
  true model as the nominal one: M_e within ``esmobc_tolerance`` of the true model's.

The experiments run in the offline batch (``ehs_runtime.runners.run_offline``), which is the lockstep
ROS graph command for command (``./ehs experiment --check-offline``), on all cores and under PyPy
where ``./ehs setup`` made it.  The samples are taken as ``./ehs identify`` takes them from a bag
(``identify.records_from_bag``): after ``--skip``, with valid sensors, not answered in the safe state,
in stretches of at least 4 segments of the longest stage.

Exit codes: 0 every plant passed, 1 the study ran and found misses, 2 bad input.
"""
from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ehs_core import jsonio
from ehs_core.files import find_config, load_param_set, load_top_mapping, load_yaml
from ehs_core.models.eha import GRAVITY
from ehs_core.params import ConfigError, ParamSet, from_mapping, pfield

KEYS = {"name", "title", "plants", "seed", "spread", "base", "lag_max", "dead_band_max", "load_max", "duration",
        "experiments", "identify", "tolerances", "floors", "esmobc", "esmobc_tolerance"}
# the bench set's parameters the fit estimates, each drawn within +-spread (the geometry D_A, V01, V02 and the
# valves are the drawings' and stay the prior's: ./ehs identify takes them from --prior)
DRAWN = ("J_A", "B", "A_f", "D_P", "beta_e", "C_t", "tau1", "tau2")
# the acceptance criteria of issue 30: J_total, B_f, A_f within 10 %; C_t, beta_e, the dead band and the lag 15 %
TOLERANCES = {"J": 0.10, "B": 0.10, "A_f": 0.10, "C_t": 0.15, "beta_e": 0.15, "dead_band": 0.15, "motor_tc": 0.15}
# absolute floors of a tolerance (a truth near zero has no relative error to speak of): the dead band
# to 0.5 % of full speed, the lag to one sample period
FLOORS = {"dead_band": 0.005 * 314.0, "motor_tc": 0.001}


@dataclass(frozen=True)
class StudyParams(ParamSet):
    """The scalar keys of an ``ident_study:`` mapping."""
    name: str = pfield("", doc="the report folder's name (default: the file's name)")
    title: str = pfield("", doc="the report's title")
    plants: int = pfield(12, doc="test plants drawn", lo=1, hi=500)
    seed: int = pfield(30, doc="seed of the draws (numpy default_rng)", lo=0, hi=2 ** 32 - 1)
    base: str = pfield("eha_bench_derived", doc="the parameter set the draws spread around (config/plants)")
    spread: float = pfield(0.35, doc="each drawn parameter uniform within +-spread of the base set's", lo=0.0,
                           hi=0.9)
    lag_max: float = pfield(0.03, doc="the drive's lag motor_tc uniform in [0, lag_max]", unit="s", lo=0.0, hi=0.2)
    dead_band_max: float = pfield(0.15, doc="the drive's dead band uniform in [0, dead_band_max] of full speed",
                                  lo=0.0, hi=0.5)
    load_max: float = pfield(20.0, doc="the load on the drum uniform in [0, load_max]", unit="kg", lo=0.0, hi=200.0)
    duration: float = pfield(0.0, doc="each fit experiment cut to this length (0 = the scenario's own; a quick "
                             "check of the study's machinery, not the acceptance)", unit="s", lo=0.0, hi=3600.0)
    esmobc_tolerance: float = pfield(0.10, doc="ESMOBC with the identified model: M_e within this share of M_e "
                                     "with the true model", lo=0.0, hi=10.0)


def load_study(path: str) -> dict:
    """Parse and validate an ``ident_study:`` file: any fault is a ConfigError naming the key."""
    p, sec = load_top_mapping(path, "ident_study", KEYS)
    exps = sec.pop("experiments", None)
    ident_args = sec.pop("identify", [])
    tol = sec.pop("tolerances", {}) or {}
    floors = sec.pop("floors", {}) or {}
    esmobc = sec.pop("esmobc", []) or []
    st = from_mapping(StudyParams, sec, "ident_study")
    try:
        load_param_set(st.base, "eha")
    except ConfigError as e:
        raise ConfigError("ident_study.base", e.message) from None
    if not isinstance(exps, dict) or not isinstance(exps.get("fit"), list) or not exps["fit"]:
        raise ConfigError("ident_study.experiments", "a mapping with 'fit': [scenario files] (and 'validate')")
    unknown = set(exps) - {"fit"}
    if unknown:
        raise ConfigError(f"ident_study.experiments.{sorted(unknown)[0]}", "unknown key; valid: fit")
    fit_docs = []
    for i, s in enumerate(exps["fit"]):
        if not isinstance(s, str):
            raise ConfigError(f"ident_study.experiments.fit[{i}]", f"a scenario file; got {s!r}")
        try:
            fit_docs.append((Path(s).stem, load_yaml(find_config(s))))
        except ConfigError as e:
            raise ConfigError(f"ident_study.experiments.fit[{i}]", e.message) from None
    if not isinstance(ident_args, list) or not all(isinstance(x, str) for x in ident_args):
        raise ConfigError("ident_study.identify", f"a list of ./ehs identify options (strings); got {ident_args!r}")
    from .identify import IdentifyError, build_parser, check_options, model_of
    try:
        a = _parse_identify(build_parser(), ident_args)
        check_options(a)
        model_of(a)
    except (IdentifyError, SystemExit) as e:
        raise ConfigError("ident_study.identify", f"not a valid ./ehs identify command line ({e})") from None
    if a.model != "eha":
        raise ConfigError("ident_study.identify", "the study draws EHA plants: --model eha")
    for what, d, default in (("tolerances", tol, TOLERANCES), ("floors", floors, FLOORS)):
        if not isinstance(d, dict):
            raise ConfigError(f"ident_study.{what}", f"a mapping parameter -> value; got {d!r}")
        for k, v in d.items():
            if k not in TOLERANCES:
                raise ConfigError(f"ident_study.{what}.{k}", f"unknown parameter; valid: {', '.join(TOLERANCES)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and 0.0 <= v <= 10.0):
                raise ConfigError(f"ident_study.{what}.{k}", f"a number in [0, 10]; got {v!r}")
    es = []
    for i, s in enumerate(esmobc):
        try:
            es.append((Path(s).stem, load_yaml(find_config(s))))
        except (ConfigError, TypeError) as e:
            raise ConfigError(f"ident_study.esmobc[{i}]", getattr(e, "message", str(e))) from None
    return {"path": str(p), "params": st, "fit": fit_docs, "identify": ident_args, "args": a,
            "tolerances": dict(TOLERANCES, **tol), "floors": dict(FLOORS, **floors), "esmobc": es}


def _parse_identify(ap, args: list):
    """``./ehs identify``'s options of the study (the bags and --out are the study's own)."""
    return ap.parse_args(["study.bag", "--out", "study.yaml", *args])


# ------------------------------------------------------------------------------------------ the plants
def draw_plants(st: StudyParams) -> list:
    """The test plants: plain dicts of the plant's parameters (the bench set's fields), its dead band
    [rad/s] and its load.  Independent of the prior the fit starts from: a seeded uniform draw around the
    base set, the same for every identification method."""
    import numpy as np
    base = load_param_set(st.base, "eha")
    rng = np.random.default_rng(st.seed)
    out = []
    for i in range(st.plants):
        p = {k: float(getattr(base, k) * (1.0 + rng.uniform(-st.spread, st.spread))) for k in DRAWN}
        if p["tau2"] > p["tau1"]:
            p["tau1"], p["tau2"] = p["tau2"], p["tau1"]
        p["motor_tc"] = float(rng.uniform(0.0, st.lag_max))
        dead_band = float(rng.uniform(0.0, st.dead_band_max) * base.omega_max)
        m = float(rng.uniform(0.0, st.load_max))
        out.append({"plant": i, "params": p, "dead_band": dead_band, "dead_band_frac": dead_band / base.omega_max,
                    "m_load": m, "r_drum": base.r_drum, "load_sign": base.load_sign})
    return out


def truth_theta(pl: dict) -> dict:
    """The fit's parameters (ident.EHA_PARAMS + motor_tc) of a drawn plant."""
    p, m, r = pl["params"], pl["m_load"], pl["r_drum"]
    return {"J": p["J_A"] + m * r * r, "B": p["B"], "A_f": p["A_f"], "tau1": p["tau1"], "tau2": p["tau2"],
            "tau_g": pl["load_sign"] * m * GRAVITY * r, "D_P": p["D_P"], "C_t": p["C_t"], "beta_e": p["beta_e"],
            "dead_band": pl["dead_band"], "motor_tc": p["motor_tc"]}


def plant_doc(doc: dict, pl: dict, whole: bool = True) -> dict:
    """A scenario document with its simulated plant replaced by the drawn one (the scenario's own plant
    set, sensors, controller and excitation otherwise).  ``whole`` False (the ESMOBC cases): the drawn
    parameters and lag, but the scenario's own load (it defines the Ch. 6 case) and no dead band (Ch. 6
    assumes a drive without one; its compensation is Ch. 7's, docs/deadzone.md)."""
    d = copy.deepcopy(doc)
    plant = d["ehs_plant"]["ros__parameters"].setdefault("plant", {})
    load = {"m_load": pl["m_load"], "r_drum": pl["r_drum"], "load_sign": pl["load_sign"]} if whole else {}
    plant["params"] = dict(plant.get("params") or {}, **pl["params"], **load)
    if whole:
        plant["dead_band"] = pl["dead_band"]
        plant.pop("dead_band_end", None)
    return d


def run_experiment(task: dict) -> dict:
    """One experiment on one plant, offline (a plain function of plain data: a pool's task).  The
    columns ./ehs identify reads from a bag: command, angle, pressures, and whether the command was
    the safe state's."""
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import scenario_from_doc
    from ehs_runtime.scenario import shortened
    t0 = time.perf_counter()
    scn = scenario_from_doc(task["doc"], f"plant {task['plant']}: {task['label']}")
    if task.get("duration"):
        scn = shortened(scn, task["duration"])
    log = run_offline(scn)
    return {"plant": task["plant"], "label": task["label"], "dt": scn.plant.run.dt, "k": list(log.k),
            "u": [float(x) for x in log.u], "y": [float(x) for x in log.y], "p1": [float(x) for x in log.p1],
            "p2": [float(x) for x in log.p2], "safe": [bool(x) for x in log.safe],
            "seconds": time.perf_counter() - t0}


def records(run: dict, skip: float, min_len: int, excluded: dict) -> list:
    """The run's samples as ./ehs identify takes a bag's (identify.records_from_bag)."""
    import numpy as np
    from . import ident
    dt = run["dt"]
    n = len(run["k"])
    after = [i for i in range(n) if run["k"][i] * dt >= skip]
    unsafe = [i for i in after if run["safe"][i]]
    ok = [i for i in after if not run["safe"][i]
          and all(math.isfinite(run[c][i]) for c in ("u", "y", "p1", "p2"))]
    excluded[run["label"]] = {"samples": n, "after_skip": len(after), "usable": len(ok), "safe_state": len(unsafe),
                              "invalid_or_missing": len(after) - len(unsafe) - len(ok)}
    out = []
    pieces = ident.contiguous(ok, min_len)
    for j, (a, b) in enumerate(pieces):
        ii = ok[a:b]
        name = run["label"] if len(pieces) == 1 else f"{run['label']}#{j}"
        out.append(ident.Record(name, dt, *(np.array([run[c][i] for i in ii]) for c in ("u", "y", "p1", "p2")),
                                source=f"plant {run['plant']}: {run['label']}", meta={"k0": run["k"][ii[0]]}))
    return out


def run_esmobc(task: dict) -> dict:
    """ESMOBC on the drawn plant with one nominal model (true or identified): M_e over the window [deg]."""
    from ehs_core.metrics import RAD2DEG, WindowError, tracking_metrics
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import scenario_from_doc
    d = copy.deepcopy(task["doc"])
    d["/**"]["ros__parameters"]["model"] = {"type": "eha", "param_set": task["base"], "params": task["model"]}
    try:
        scn = scenario_from_doc(d, f"plant {task['plant']}: {task['label']} ({task['which']} model)")
        log = run_offline(scn)
        r = scn.plant.run
        me = tracking_metrics(log.t, log.e, r.window_t0, r.window_t1).scaled(RAD2DEG).M_e
    except (ConfigError, WindowError, ValueError, FloatingPointError, OverflowError) as e:
        return {**{k: task[k] for k in ("plant", "label", "which")}, "M_e_deg": math.inf, "error": str(e)}
    return {**{k: task[k] for k in ("plant", "label", "which")}, "M_e_deg": float(me), "error": ""}


# ----------------------------------------------------------------------------------------- the scoring
def score(truth: dict, judged: dict, tolerances: dict, floors: dict) -> dict:
    """Per judged parameter (those with a tolerance): the error, whether it is within tolerance, whether
    the 95 % interval covers the truth, and the verdict - hit, miss (not identified: the tool's reason)
    or wrong (identified, out of tolerance)."""
    out = {}
    for k, tol in tolerances.items():
        if k not in judged:
            continue
        j, t = judged[k], truth[k]
        err = j["value"] - t
        allowed = max(tol * abs(t), floors.get(k, 0.0))
        within = abs(err) <= allowed
        covers = math.isfinite(j["ci95"]) and abs(err) <= j["ci95"]
        verdict = ("hit" if within else "wrong") if j["identified"] else "miss"
        out[k] = {"truth": t, "value": j["value"], "error": err, "rel_error": err / t if t else math.nan,
                  "allowed": allowed, "within": within, "ci95": j["ci95"], "covers": covers,
                  "identified": j["identified"], "why_not": j["why_not"], "verdict": verdict}
    return out


def summarise(rows: list, tol: float) -> dict:
    """The study's totals: hits, misses and wrong estimates per parameter, the intervals' coverage, the
    ESMOBC ratios, the time per plant."""
    per = {}
    for r in rows:
        for k, s in r["score"].items():
            d = per.setdefault(k, {"hit": 0, "miss": 0, "wrong": 0, "covered": 0, "identified": 0})
            d[s["verdict"]] += 1
            if s["identified"]:
                d["identified"] += 1
                d["covered"] += int(s["covers"])
    ident_n = sum(d["identified"] for d in per.values())
    covered = sum(d["covered"] for d in per.values())
    ratios = [x["ratio"] for r in rows for x in r.get("esmobc", [])]
    passed = [r for r in rows if r["passed"]]
    return {"plants": len(rows), "passed": len(passed), "per_parameter": per,
            "coverage_95": covered / ident_n if ident_n else math.nan, "identified_estimates": ident_n,
            "esmobc_within": sum(abs(x - 1.0) <= tol for x in ratios), "esmobc_runs": len(ratios),
            "esmobc_worst_ratio": max(ratios, key=lambda x: abs(x - 1.0)) if ratios else math.nan,
            "fit_seconds_median": sorted(r["fit_seconds"] for r in rows)[len(rows) // 2] if rows else math.nan,
            "fit_seconds_max": max((r["fit_seconds"] for r in rows), default=math.nan)}


def report_md(st: StudyParams, study: dict, rows: list, summ: dict, wall: float) -> str:
    tols = study["tolerances"]
    keys = [k for k in tols if any(k in r["score"] for r in rows)]
    lines = [f"# {st.title or st.name}", "",
             f"`./ehs ident-study {study['path']}`: {summ['plants']} plants drawn around `{st.base}` (seed "
             f"{st.seed}: every fitted parameter +-{100 * st.spread:.0f} %, lag 0-{1e3 * st.lag_max:.0f} ms, dead "
             f"band 0-{100 * st.dead_band_max:.0f} % of full speed, load 0-{st.load_max:g} kg), each identified "
             f"with `./ehs identify BAGS {' '.join(study['identify'])}`.  {wall:.0f} s in all.", "",
             f"**{summ['passed']} of {summ['plants']} plants passed** (every judged parameter identified and "
             f"within tolerance{', ESMOBC within ' + format(100 * st.esmobc_tolerance, '.0f') + ' %' if study['esmobc'] else ''}).  "
             f"Coverage of the 95 % intervals: {_pct(summ['coverage_95'])} of {summ['identified_estimates']} "
             f"identified estimates.  Fit time per plant: median {summ['fit_seconds_median']:.0f} s, max "
             f"{summ['fit_seconds_max']:.0f} s.", "",
             "Per parameter (tolerance; hit = identified and within it, miss = the tool said not identified, "
             "wrong = it said identified and was not within it):", "",
             "| parameter | tolerance | hit | miss | wrong | intervals covering |", "|---|---|---|---|---|---|"]
    for k in keys:
        d = summ["per_parameter"][k]
        fl = study["floors"].get(k)
        lines.append(f"| {k} | {100 * tols[k]:.0f} %{f' (or {fl:g})' if fl else ''} | {d['hit']} | {d['miss']} | "
                     f"{d['wrong']} | {d['covered']}/{d['identified']} |")
    lines += ["", "Per plant: the relative error of each estimate (`*` not identified, `!` identified but out of "
              "tolerance), the fit's time and its stages' stopping criteria.", "",
              "| plant | lag ms | dead band % | load kg | " + " | ".join(keys) + " | fit s | stages | ESMOBC M_e ratio |",
              "|" + "---|" * (len(keys) + 7)]
    for r in rows:
        pl = r["plant"]
        cells = []
        for k in keys:
            s = r["score"].get(k)
            if s is None:
                cells.append("")
                continue
            mark = {"hit": "", "miss": "*", "wrong": "!"}[s["verdict"]]
            cells.append(f"{100 * s['rel_error']:+.1f}{mark}" if math.isfinite(s["rel_error"])
                         else f"{s['error']:+.3g}{mark}")
        es = ", ".join(f"{x['ratio']:.3f}" for x in r.get("esmobc", [])) or "-"
        lines.append(f"| {pl['plant']} | {1e3 * pl['params']['motor_tc']:.1f} | {100 * pl['dead_band_frac']:.1f} | "
                     f"{pl['m_load']:.1f} | " + " | ".join(cells) + f" | {r['fit_seconds']:.0f} | "
                     + "/".join(s.split(":")[0] for s in r["stopped_by"]) + f" | {es} |")
    lines += ["", "Why not identified, per plant:", ""]
    for r in rows:
        whys = {k: s["why_not"] for k, s in r["score"].items() if s["verdict"] == "miss"}
        if r.get("error"):
            lines.append(f"- plant {r['plant']['plant']}: {r['error']}")
        for k, w in whys.items():
            lines.append(f"- plant {r['plant']['plant']}, {k}: {w}")
    return "\n".join(lines) + "\n"


def _pct(x) -> str:
    return f"{100 * x:.0f} %" if isinstance(x, float) and math.isfinite(x) else "n/a"


# ------------------------------------------------------------------------------------------- the study
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs ident-study", description=__doc__.split("\n\n")[0])
    ap.add_argument("study", help="an ident_study file (config/studies/ident_eha_montecarlo.yaml)")
    ap.add_argument("--out", default="", help="report folder (default: runs/ident_study_NAME)")
    ap.add_argument("--plants", type=int, default=0, help="only the first N plants (0: the file's)")
    ap.add_argument("--workers", type=int, default=0, help="processes for the experiments (0: one per core)")
    ap.add_argument("--interpreter", default="auto", choices=("auto", "cpython", "pypy"),
                    help="the experiments' Python (auto: PyPy where ./ehs setup made it; the same results)")
    a = ap.parse_args(argv)
    log = (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        study = load_study(a.study)
        if a.plants < 0 or a.plants > 500 or not 0 <= a.workers <= 64:
            raise ConfigError("--plants/--workers", "--plants 0 to 500, --workers 0 to 64")
    except ConfigError as e:
        print(f"ehs ident-study: {e}", file=sys.stderr)
        return 2
    from . import ident, identify, workers as wk
    st = study["params"]
    name = st.name or Path(study["path"]).stem
    out = Path(a.out or f"runs/ident_study_{name}")
    out.mkdir(parents=True, exist_ok=True)
    plants = draw_plants(st)[:a.plants or None]
    ia = study["args"]
    prior_name, fx, free, stages = identify.model_of(ia)
    t_start = time.perf_counter()
    ex = wk.make(a.workers or ident.default_workers(), a.interpreter)
    log(f"ident-study {name}: {len(plants)} plants, {len(study['fit'])} experiments each, on {ex.name}")
    try:
        tasks = [{"plant": pl["plant"], "label": lab, "doc": plant_doc(doc, pl), "duration": st.duration}
                 for pl in plants for lab, doc in study["fit"]]
        t0 = time.perf_counter()
        runs = ex.map(run_experiment, tasks)
        log(f"  experiments: {len(runs)} offline runs in {time.perf_counter() - t0:.0f} s")
        rows = []
        for pl in plants:
            row = {"plant": pl, "truth": truth_theta(pl), "excluded": {}, "error": ""}
            recs = []
            for r in runs:
                if r["plant"] == pl["plant"]:
                    recs += records(r, ia.skip, 4 * max(stages), row["excluded"])
            t0 = time.perf_counter()
            if not recs:
                row.update(score={k: {"verdict": "miss", "identified": False, "covers": False, "why_not":
                                      "no usable stretch of samples (the experiment tripped its guard?)",
                                      "rel_error": math.nan, "error": math.nan}
                                  for k in study["tolerances"]},
                           fit_seconds=0.0, stopped_by=[], passed=False, error="no usable records", theta={})
                rows.append(row)
                continue
            log(f"plant {pl['plant']}: lag {1e3 * pl['params']['motor_tc']:.1f} ms, dead band "
                f"{pl['dead_band']:.1f} rad/s, load {pl['m_load']:.1f} kg; {len(recs)} record(s)")
            try:
                res = identify.fit(ia, recs, fx, free, stages, log=None)
            except (ValueError, FloatingPointError, np_linalg_error()) as e:
                row.update(score={}, fit_seconds=time.perf_counter() - t0, stopped_by=[], passed=False,
                           error=f"the fit failed: {type(e).__name__}: {e}", theta={})
                rows.append(row)
                log(f"  {row['error']}")
                continue
            row["fit_seconds"] = time.perf_counter() - t0
            judged = identify.judge(res)
            row["theta"] = dict(res.theta)
            row["stopped_by"] = [s.stopped_by for s in res.stages]
            row["score"] = score(row["truth"], judged, study["tolerances"], study["floors"])
            load = (pl["m_load"], pl["r_drum"], pl["load_sign"])
            row["model"] = fx.param_set_values(res.theta, load)
            row["verdict"] = identify.verdict(fx.kind, judged)[0]
            rows.append(row)
            log(f"  fitted in {row['fit_seconds']:.0f} s ({row['verdict']}): " + ", ".join(
                f"{k} {100 * s['rel_error']:+.1f} %{'' if s['identified'] else ' (not identified)'}"
                for k, s in row["score"].items() if math.isfinite(s["rel_error"])))
        # ESMOBC: each plant with its identified model and with its true model as the nominal one
        etasks = []
        for row in rows:
            if not row.get("model"):
                continue
            pl = row["plant"]
            true_model = {k: v for k, v in row["model"].items() if k != "motor_tc"}
            true_model.update({k: pl["params"][k] for k in DRAWN})
            for lab, doc in study["esmobc"]:
                d = plant_doc(doc, pl, whole=False)
                for which, model in (("true", true_model),
                                     ("identified", {k: v for k, v in row["model"].items() if k != "motor_tc"})):
                    etasks.append({"plant": pl["plant"], "label": lab, "which": which, "doc": d, "model": model,
                                   "base": st.base})
        if etasks:
            t0 = time.perf_counter()
            eres = ex.map(run_esmobc, etasks)
            log(f"  ESMOBC: {len(eres)} offline runs in {time.perf_counter() - t0:.0f} s")
            for row in rows:
                if not row.get("model"):
                    continue                     # no fit: no model to run ESMOBC with
                mine = [e for e in eres if e["plant"] == row["plant"]["plant"]]
                row["esmobc"] = []
                for lab, _doc in study["esmobc"]:
                    tr = next(e for e in mine if e["label"] == lab and e["which"] == "true")
                    idn = next(e for e in mine if e["label"] == lab and e["which"] == "identified")
                    row["esmobc"].append({"scenario": lab, "true_M_e_deg": tr["M_e_deg"],
                                          "identified_M_e_deg": idn["M_e_deg"],
                                          "ratio": idn["M_e_deg"] / tr["M_e_deg"] if tr["M_e_deg"] > 0 else math.inf,
                                          "error": tr["error"] or idn["error"]})
    finally:
        ex.close()
    for row in rows:
        ok_params = bool(row["score"]) and all(s["verdict"] == "hit" for s in row["score"].values())
        ok_es = all(abs(x["ratio"] - 1.0) <= st.esmobc_tolerance for x in row.get("esmobc", []))
        row["passed"] = ok_params and ok_es and not row["error"]
    wall = time.perf_counter() - t_start
    summ = summarise(rows, st.esmobc_tolerance)
    (out / "study.json").write_text(jsonio.dumps({"study": study["path"], "identify": study["identify"],
                                                  "summary": summ, "plants": rows, "seconds": wall}, indent=1))
    (out / "report.md").write_text(report_md(st, study, rows, summ, wall))
    log(f"ident-study: {summ['passed']} of {summ['plants']} plants passed; coverage {_pct(summ['coverage_95'])}; "
        f"{wall:.0f} s; report {out}/report.md")
    return 0 if summ["passed"] == summ["plants"] else 1


def np_linalg_error():
    import numpy as np
    return np.linalg.LinAlgError


if __name__ == "__main__":
    raise SystemExit(main())
