"""Grid and Monte-Carlo studies over scenario fields: many offline closed-loop runs (issue 20).

    ./ehs sweep config/studies/ch4_robustness.yaml [--out DIR] [--workers N] [--interpreter auto|cpython|pypy]
                                                   [--ray auto|HOST:PORT] [--json]

A study file::

    study:
      name: ch4_robustness
      title: "Ch. 4 slow: DESMO-BC vs DESO-BC vs SESO-BC under +-20 % parameter error"
      cases:                                   # the configurations compared, each a scenario
        - {label: DESMO-BC, scenario: scenarios/ch4_slow_desmo_bc.yaml}
        - {label: DESO-BC, scenario: scenarios/ch4_slow_deso_bc.yaml}
      mode: monte_carlo                        # monte_carlo (samples draws) | grid (every combination)
      samples: 100
      seed: 1
      duration: 20.0                           # optional: cut every run (window: its second half)
      vary:                                    # dotted scenario fields
        plant.params.J: {uniform: [-0.2, 0.2], relative: true}     # J_true = J_base (1 + U(-0.2, 0.2))
        plant.params.B: {normal: [0.0, 0.1], relative: true}
        controller.params.k1: {values: [300.0, 450.0]}             # grid (mode grid) or a uniform choice

Every point is an offline run in the sampled semantics (what the bench computes: ehs_runtime.runners),
with the metrics of ``./ehs compare`` in the scenario's window.  Point i of case c draws its values from
``numpy.random.default_rng([seed, i])``: the same point gets the same values and the same result,
whatever runs it (one process, a pool, a Ray cluster) and in whatever order.  Field paths: ``run.*`` and
``model.*`` are the shared section's; ``plant.*``, ``disturbance.*``, ``sensors.*`` the plant node's;
``trajectory.*``, ``controller.*``, ``observer.*``, ``guard.*``, ``output.*``, ``excitation.*`` the
controller's.

Output folder: ``results.csv`` (one row per case and point: the drawn values and the metrics),
``results.json``, ``report.md`` with, per case, the metric's distribution (histogram), the worst points
and the sensitivity of M_e to each varied field (Spearman's rank correlation), ``plots/``.
"""
from __future__ import annotations

import argparse
import copy
import csv
import itertools
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ehs_core import jsonio
from ehs_core.files import find_config, load_top_mapping, load_yaml
from ehs_core.params import ConfigError

SHARED_ROOTS = ("run", "model")
PLANT_ROOTS = ("plant", "disturbance", "sensors", "lockstep")
CONTROLLER_ROOTS = ("trajectory", "controller", "observer", "guard", "output", "excitation")
STUDY_KEYS = {"name", "title", "cases", "mode", "samples", "seed", "duration", "vary", "tune"}
METRICS = {"M_e": "deg, (3.41) in the window", "mu_e": "deg, (3.42)", "sigma_e": "deg, (3.43)",
           "rms": "deg, RMS error in the window", "max_abs_u": "command unit, largest |u|",
           "u_rms": "command unit, RMS of u (effort)", "u_tv": "command unit/s, total variation of u per second "
           "(chattering)", "saturated_pct": "% of samples at the output limit",
           "safe_pct": "% of samples the guard held the actuator safe"}


def section_of(path: str) -> str:
    root = path.split(".", 1)[0]
    if root in SHARED_ROOTS:
        return "/**"
    if root in PLANT_ROOTS:
        return "ehs_plant"
    if root in CONTROLLER_ROOTS:
        return "ehs_controller"
    raise ConfigError(path, f"unknown section '{root}'; a field starts with one of "
                            f"{', '.join(SHARED_ROOTS + PLANT_ROOTS + CONTROLLER_ROOTS)}")


def set_field(doc: dict, path: str, value) -> None:
    node = doc.setdefault(section_of(path), {}).setdefault("ros__parameters", {})
    keys = path.split(".")
    for k in keys[:-1]:
        nxt = node.get(k)
        if not isinstance(nxt, dict):
            nxt = node[k] = {}
        node = nxt
    node[keys[-1]] = value


def base_value(scn, path: str) -> float:
    """The resolved value of ``path`` in a loaded scenario (the base of a relative variation)."""
    root, rest = path.split(".", 1)
    if root == "plant" and rest.startswith("params."):
        obj = scn.plant.true.params
        rest = rest[len("params."):]
    elif root == "model" and rest.startswith("params."):
        obj = scn.controller.nominal.params
        rest = rest[len("params."):]
    elif root == "controller" and rest.startswith("params."):
        obj = scn.controller.controller_params
        rest = rest[len("params."):]
    elif root == "observer" and rest.startswith("params."):
        obj = scn.controller.observer_params
        rest = rest[len("params."):]
    elif root in PLANT_ROOTS:
        obj = getattr(scn.plant, root)
    elif root in CONTROLLER_ROOTS:
        obj = getattr(scn.controller, root)
    else:
        obj = getattr(scn.plant, root)
    for k in rest.split("."):
        if not hasattr(obj, k):
            raise ConfigError(path, f"no such field in the scenario ({type(obj).__name__} has no '{k}')")
        obj = getattr(obj, k)
    if not isinstance(obj, (int, float)):
        raise ConfigError(path, f"not a number ({obj!r}): only numeric fields can vary")
    return float(obj)


class Variation:
    """One ``vary`` entry: a value list (grid), a uniform or a normal draw, absolute or relative."""

    def __init__(self, path: str, spec):
        if not isinstance(spec, dict):
            raise ConfigError(f"vary.{path}", "expected a mapping {values: [...]} | {uniform: [lo, hi]} | "
                                              "{normal: [mean, std]}, with relative: true|false")
        unknown = set(spec) - {"values", "uniform", "normal", "relative"}
        if unknown:
            raise ConfigError(f"vary.{path}.{sorted(map(str, unknown))[0]}", "unknown key; valid: values, uniform, normal, "
                                                                   "relative")
        kinds = [k for k in ("values", "uniform", "normal") if k in spec]
        if len(kinds) != 1:
            raise ConfigError(f"vary.{path}", "give exactly one of values, uniform, normal")
        self.path, self.kind, self.arg = path, kinds[0], spec[kinds[0]]
        rel = spec.get("relative", False)
        if not isinstance(rel, bool):
            raise ConfigError(f"vary.{path}.relative", f"true or false, not {rel!r}")
        self.relative = rel
        where = f"vary.{path}.{self.kind}"
        if self.kind == "values":
            if not isinstance(self.arg, list) or not self.arg:
                raise ConfigError(where, "a non-empty list")
            if len(self.arg) > MAX_POINTS:
                raise ConfigError(where, f"{len(self.arg)} values; at most {MAX_POINTS}")
            check_values(where, self.arg)
            for i, x in enumerate(self.arg):
                if isinstance(x, str) and self.relative:
                    raise ConfigError(f"{where}[{i}]", f"relative: true needs numbers, not {x!r}")
        else:
            if not (isinstance(self.arg, list) and len(self.arg) == 2 and all(is_number(x) for x in self.arg)):
                raise ConfigError(where, "two numbers")
            if not finite_span(*self.arg):
                raise ConfigError(where, f"finite numbers whose difference is finite, not {self.arg!r}")
            a, b = self.arg
            if self.kind == "uniform" and b < a:
                raise ConfigError(where, f"[lo, hi] with lo <= hi, not {self.arg!r}")
            if self.kind == "normal" and b < 0.0:
                raise ConfigError(where, f"[mean, std] with std >= 0, not {self.arg!r}")
            self.arg = [float(x) for x in self.arg]
        section_of(path)

    def draw(self, rng):
        if self.kind == "values":
            return self.arg[int(rng.integers(len(self.arg)))]
        if self.kind == "uniform":
            return float(rng.uniform(*self.arg))
        return float(rng.normal(*self.arg))

    def value(self, raw, base: float):
        return base * (1.0 + raw) if self.relative else raw


MAX_POINTS = 10_000          # points of a study (samples, or a grid's combinations): ~1 h per case here
MAX_DURATION = 86_400.0      # s: a study's run length, as run.duration's


def finite_span(lo, hi) -> bool:
    """Two finite numbers whose difference is finite too (a draw between them cannot overflow)."""
    return is_finite_number(lo) and is_finite_number(hi) and math.isfinite(float(hi) - float(lo))


def check_values(where: str, xs: list) -> None:
    """Each of a study's listed values is a finite number, or a word for a choice field (a grid over
    output.dead_zone); else a ConfigError naming the item."""
    for i, x in enumerate(xs):
        if not (isinstance(x, str) or is_finite_number(x)):
            raise ConfigError(f"{where}[{i}]", f"a finite number or a choice's name, not {x!r}")


def is_finite_number(x) -> bool:
    """A number (not a bool) that is finite as a float (an integer too large for one is not)."""
    if not is_number(x):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def _count(st: dict, key: str, default: int, lo: int, hi: int) -> int:
    v = st.get(key, default)
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConfigError(f"study.{key}", f"an integer in [{lo}, {hi}], not {v!r}")
    return v


def load_study(path: str) -> dict:
    _p, st = load_top_mapping(path, "study", STUDY_KEYS)
    cases = st.get("cases")
    if not isinstance(cases, list) or not cases:
        raise ConfigError("study.cases", "a non-empty list of {label, scenario}")
    for i, c in enumerate(cases):
        if not isinstance(c, dict) or set(c) - {"label", "scenario", "overlay"} or "scenario" not in c:
            raise ConfigError(f"study.cases[{i}]", "expected {label, scenario[, overlay]}")
        if not isinstance(c["scenario"], str) or not c["scenario"].strip():
            raise ConfigError(f"study.cases[{i}].scenario", f"a scenario file name; got {c['scenario']!r}")
        lb = c.get("label", c["scenario"])
        if isinstance(lb, bool) or not isinstance(lb, (str, int, float)) or not str(lb).strip():
            raise ConfigError(f"study.cases[{i}].label", f"a name for the case; got {lb!r}")
        c["label"] = str(lb)
    labels = [c["label"] for c in cases]
    if len(set(labels)) != len(labels):
        raise ConfigError("study.cases", "labels must be unique")
    st["mode"] = st.get("mode", "monte_carlo")
    if st["mode"] not in ("monte_carlo", "grid"):
        raise ConfigError("study.mode", "monte_carlo or grid")
    vary = st.get("vary") or {}
    if not isinstance(vary, dict) or not all(isinstance(p, str) for p in vary):
        raise ConfigError("study.vary", f"a mapping of dotted scenario fields to variations; got {vary!r}")
    st["vary"] = [Variation(p, s) for p, s in vary.items()]
    if st["mode"] == "grid" and any(v.kind != "values" for v in st["vary"]):
        raise ConfigError("study.vary", "a grid study varies by value lists only")
    st["samples"] = _count(st, "samples", 1, 1, MAX_POINTS)
    st["seed"] = _count(st, "seed", 0, 0, 2 ** 63 - 1)
    if st["mode"] == "grid":
        combos = math.prod(len(v.arg) for v in st["vary"])
        if combos > MAX_POINTS:
            raise ConfigError("study.vary", f"the grid has {combos} points; at most {MAX_POINTS}")
    d = st.get("duration")
    if d is not None and (not is_number(d) or not 0.0 < d <= MAX_DURATION):
        raise ConfigError("study.duration", f"a run length in (0, {MAX_DURATION:g}] s, not {d!r}")
    for k in ("name", "title"):
        if st.get(k) is not None and not isinstance(st[k], (str, int, float)) or isinstance(st.get(k), bool):
            raise ConfigError(f"study.{k}", f"a text; got {st[k]!r}")
    st["name"] = str(st.get("name") or Path(path).stem)
    st["title"] = str(st.get("title") or st["name"])
    return st


def points(st: dict) -> list:
    """The study's points: [(index, {path: raw value})], the same for every case."""
    if st["mode"] == "grid":
        grids = [v.arg for v in st["vary"]]
        return [(i, {v.path: x for v, x in zip(st["vary"], combo)})
                for i, combo in enumerate(itertools.product(*grids))]
    out = []
    for i in range(st["samples"]):
        rng = np.random.default_rng([st["seed"], i])
        out.append((i, {v.path: v.draw(rng) for v in st["vary"]}))
    return out


def run_point(task: dict) -> dict:
    """One offline closed-loop run (a plain function of plain data: a pool's or a Ray task's)."""
    from ehs_runtime.batch import digest
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import scenario_from_doc, shortened
    from ehs_core.metrics import RAD2DEG, WindowError, tracking_metrics
    doc = copy.deepcopy(task["doc"])
    for path, value in task["values"].items():
        set_field(doc, path, value)
    t0 = time.perf_counter()
    try:
        scn = scenario_from_doc(doc, f"{task['row']['case']} point {task['row']['point']}")
        if task.get("duration"):
            scn = shortened(scn, task["duration"])
        log = run_offline(scn)
    except ConfigError as e:
        return {**task["row"], "error": f"{e.path}: {e.message}"}
    r = scn.plant.run
    try:
        m = tracking_metrics(log.t, log.e, r.window_t0, r.window_t1).scaled(RAD2DEG)
        met = {"M_e": m.M_e, "mu_e": m.mu_e, "sigma_e": m.sigma_e, "rms": m.rms}
    except (WindowError, ValueError):
        met = {"M_e": math.inf, "mu_e": math.inf, "sigma_e": math.inf, "rms": math.inf}
    # sums by math.fsum (correctly rounded): the same bits under CPython and PyPy, whatever numpy's
    # summation order (numpy's pairwise/SIMD sums differed in the last bit between the two)
    u = [float(x) for x in log.u]
    dur = float(log.t[-1] - log.t[0]) if len(log.t) > 1 else 1.0
    out = {**task["row"], **met, "max_abs_u": max(abs(x) for x in u),
           "u_rms": math.sqrt(math.fsum(x * x for x in u) / len(u)),                  # control effort
           "u_tv": math.fsum(abs(b - a) for a, b in zip(u, u[1:])) / dur,             # chattering per second
           "saturated_pct": 100.0 * float(np.mean(np.array(log.saturated, dtype=bool))),
           "safe_pct": 100.0 * float(np.mean(np.array(log.safe, dtype=bool))),
           "seconds": time.perf_counter() - t0, "digest": digest(log), "error": ""}
    return out


def case_doc(c: dict, where: str) -> dict:
    """A case's scenario document, with its overlay file(s) on top (``overlay:``, e.g. TUNED gains)."""
    from ehs_runtime.scenario import apply_overlay_files
    doc = load_yaml(find_config(c["scenario"]))
    return doc if c.get("overlay") is None else apply_overlay_files(doc, c["overlay"], f"{where}.overlay")


def tasks(st: dict) -> list:
    from ehs_runtime.scenario import scenario_from_doc
    out = []
    pts = points(st)
    for i, c in enumerate(st["cases"]):
        label = c.get("label", c["scenario"])
        doc = case_doc(c, f"study.cases[{i}]")
        base = scenario_from_doc(doc, f"{c['scenario']} (case {label})")
        bases = {v.path: base_value(base, v.path) if v.relative else None for v in st["vary"]}
        for k, raw in pts:
            vals = {}
            for v in st["vary"]:
                vals[v.path] = v.value(raw[v.path], bases[v.path]) if v.relative else raw[v.path]
            row = {"case": label, "point": k, **{p: x for p, x in vals.items()}}
            out.append({"doc": doc, "values": vals, "duration": st.get("duration"), "row": row})
    return out


def execute(task_list: list, workers: int = 1, interpreter: str = "cpython", ray: str = "") -> tuple[list, str]:
    """Every task on the executor asked for (ehs_tools.workers: this process, a local pool of
    ``workers`` CPython or PyPy processes, a Ray cluster): (results in task order, the executor's name)."""
    from . import workers as W
    ex = W.make(workers, interpreter, ray)
    try:
        return ex.map(run_point, task_list), ex.name
    finally:
        ex.close()


def is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def fmt(x) -> str:
    """A varied value in a table: a number to 4 digits, a choice (e.g. ``output.dead_zone``) as it is."""
    return f"{x:.4g}" if is_number(x) else str(x)


def spearman(x, y) -> float:
    """Spearman's rank correlation; NaN for fewer than 3 finite pairs, a constant, or a non-numeric
    variation (a choice between strings has no order to correlate)."""
    if not all(is_number(v) for v in x):
        return math.nan
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return math.nan
    rx = np.argsort(np.argsort(x[ok])).astype(float)
    ry = np.argsort(np.argsort(y[ok])).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1])


def summarise(st: dict, rows: list) -> dict:
    out = {}
    for c in st["cases"]:
        label = c.get("label", c["scenario"])
        rr = [r for r in rows if r["case"] == label]
        me = np.array([r.get("M_e", math.nan) for r in rr], float)
        fin = me[np.isfinite(me)]
        worst = sorted(rr, key=lambda r: -(r.get("M_e", math.inf) if math.isfinite(r.get("M_e", math.inf))
                                            else 1e300))[:5]
        out[label] = {
            "runs": len(rr), "failed": int(sum(1 for r in rr if r.get("error") or not math.isfinite(r.get("M_e", math.nan)))),
            "M_e_mean": float(fin.mean()) if len(fin) else math.nan,
            "M_e_median": float(np.median(fin)) if len(fin) else math.nan,
            "M_e_p95": float(np.percentile(fin, 95)) if len(fin) else math.nan,
            "M_e_max": float(fin.max()) if len(fin) else math.nan,
            "worst": [{"point": r["point"], "M_e": r.get("M_e"), **{v.path: r[v.path] for v in st["vary"]}}
                      for r in worst],
            "sensitivity": {v.path: spearman([r[v.path] for r in rr], me) for v in st["vary"]},
        }
    return out


def write_rows(st: dict, rows: list, out: Path, wall: float, where: str) -> None:
    """results.csv and results.json; written as soon as the runs are in, before anything summarises them
    (a report that fails loses no run)."""
    out.mkdir(parents=True, exist_ok=True)
    cols = ["case", "point"] + [v.path for v in st["vary"]] + list(METRICS) + ["seconds", "digest", "error"]
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    (out / "results.json").write_text(jsonio.dumps({"study": st["name"], "rows": rows, "summary": None,
                                                    "seconds": wall, "executor": where}, indent=1))


def write_report(st: dict, rows: list, summary: dict, out: Path, wall: float, where: str) -> None:
    """report.md and the histogram, after write_rows; results.json gets the summary."""
    (out / "results.json").write_text(jsonio.dumps({"study": st["name"], "rows": rows, "summary": summary,
                                                    "seconds": wall, "executor": where}, indent=1))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    (out / "plots").mkdir(exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label in summary:
        me = [r["M_e"] for r in rows if r["case"] == label and math.isfinite(r.get("M_e", math.nan))]
        if me:
            ax.hist(me, bins=30, alpha=0.5, label=label)
    ax.set_xlabel("M_e [deg]")
    ax.set_ylabel("runs")
    ax.legend()
    ax.set_title(st["title"])
    fig.tight_layout()
    fig.savefig(out / "plots" / "M_e_histogram.png", dpi=110)
    plt.close(fig)
    L = [f"# {st['title']}", "",
         f"{len(rows)} offline runs ({st['mode']}, {len(rows) // max(len(summary), 1)} points x {len(summary)} cases, "
         f"seed {st['seed']}) in {wall:.1f} s on {where}: {len(rows) / wall:.2f} runs/s.", "",
         "| case | runs | failed | M_e mean | median | p95 | max |", "|---|---:|---:|---:|---:|---:|---:|"]
    for label, s in summary.items():
        L.append(f"| {label} | {s['runs']} | {s['failed']} | {s['M_e_mean']:.4f} | {s['M_e_median']:.4f} | "
                 f"{s['M_e_p95']:.4f} | {s['M_e_max']:.4f} |")
    L += ["", "![M_e](plots/M_e_histogram.png)", "", "## Sensitivity of M_e (Spearman's rank correlation)", "",
          "| field | " + " | ".join(summary) + " |", "|---|" + "---:|" * len(summary)]
    for v in st["vary"]:
        L.append(f"| {v.path} | " + " | ".join(f"{summary[c]['sensitivity'][v.path]:+.2f}" for c in summary) + " |")
    L += ["", "## Worst points", ""]
    for label, s in summary.items():
        L += [f"**{label}**", "", "| point | M_e | " + " | ".join(v.path for v in st["vary"]) + " |",
              "|---:|---:|" + "---:|" * len(st["vary"])]
        for w in s["worst"]:
            L.append(f"| {w['point']} | {w['M_e']:.4f} | " + " | ".join(fmt(w[v.path]) for v in st["vary"]) + " |")
        L.append("")
    if st["mode"] == "grid":
        # a grid is read point by point: every case's M_e side by side
        L += ["## Every point (M_e [deg])", "",
              "| point | " + " | ".join(v.path for v in st["vary"]) + " | " + " | ".join(summary) + " |",
              "|---:|" + "---:|" * (len(st["vary"]) + len(summary))]
        by = {(r["case"], r["point"]): r for r in rows}
        for k, raw in points(st):
            cells = []
            for label in summary:
                r = by.get((label, k), {})
                cells.append(r["error"] if r.get("error") else f"{r.get('M_e', math.nan):.4f}")
            L.append(f"| {k} | " + " | ".join((f"x(1{raw[v.path]:+.4g})" if v.relative else fmt(raw[v.path]))
                                         for v in st["vary"]) + " | " + " | ".join(cells) + " |")
        L.append("")
    (out / "report.md").write_text("\n".join(L) + "\n")


def main(argv=None) -> int:
    from . import workers as W
    ap = argparse.ArgumentParser(prog="ehs sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("study", help="study file (config/studies/...)")
    ap.add_argument("--out", default="", help="report folder (default: runs/sweep_NAME)")
    W.add_options(ap, "points")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    try:
        st = load_study(a.study)
        tl = tasks(st)
    except ConfigError as e:
        print(f"ehs sweep: {e}", file=sys.stderr)
        return 2
    out = Path(a.out or f"runs/sweep_{st['name']}")
    t0 = time.perf_counter()
    try:
        rows, where = execute(tl, a.workers, a.interpreter, a.ray)
    except RuntimeError as e:
        print(f"ehs sweep: {e}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    write_rows(st, rows, out, wall, where)
    summary = summarise(st, rows)
    write_report(st, rows, summary, out, wall, where)
    if a.json:
        print(json.dumps(json.loads(jsonio.dumps({"executor": where, "seconds": wall, "cases": summary})), indent=1))
    else:
        print(f"{len(rows)} runs in {wall:.1f} s ({len(rows) / wall:.2f} runs/s, {where}): {out}/report.md")
        for label, s in summary.items():
            print(f"  {label:16s} M_e mean {s['M_e_mean']:.4f}  p95 {s['M_e_p95']:.4f}  max {s['M_e_max']:.4f} deg"
                  f"  failed {s['failed']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
