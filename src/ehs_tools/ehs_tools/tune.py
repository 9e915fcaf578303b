"""Gain tuning with Optuna over a Monte-Carlo set of plants (issue 20).

    ./ehs tune STUDY.yaml [--trials N] [--out DIR] [--overlay FILE] [--workers N]
                          [--interpreter auto|cpython|pypy] [--ray auto|HOST:PORT] [--fresh] [--json]

A tuning study is a sweep study (ehs_tools.sweep: one case, the scenario tuned; ``vary``, ``samples``
and ``seed``: the Monte-Carlo set of plant draws) with a ``tune`` section::

    tune:
      trials: 60                    # trials in all (a resumed study runs the missing ones)
      seed: 1                       # the sampler's seed (trial k samples with seed + k)
      sampler: tpe                  # tpe | nsga2 | random
      startup: 10                   # tpe: random trials before the model
      nominal: true                 # the set includes the nominal plant (no parameter error): draw 0
      baseline: true                # trial 0 = the scenario's own gains (the thesis's), the one to beat
      params:                       # the searched gains: controller.* / observer.* / guard.* / output.*
        controller.params.k1: {low: 20.0, high: 400.0, log: true}
        observer.params.omega1: {low: 10.0, high: 200.0, log: true}
      objectives:                   # one: single-objective; more: a Pareto front (all minimised)
        - {metric: M_e, over: max}              # over the set: max | mean | median | quantile (q: 0.9)
        - {metric: u_tv, over: mean}
      constraints:                  # each: aggregate <= le (a trial breaking one is infeasible)
        - {metric: saturated_pct, over: max, le: 5.0}
      prune_every: 4                # evaluate the set in chunks of 4 runs; stop a hopeless trial early

A trial runs its gains on every plant of the set (offline, sampled: what the bench computes) through
ehs_tools.workers, so the runs of one trial go in parallel (a local pool, PyPy workers or Ray tasks) while
Optuna's loop stays sequential: the same seed gives the same trials and the same result wherever the
runs execute.  A trial is stopped after a chunk (pruned) when a run failed (a ConfigError, a guard trip,
no finite metric: it cannot be feasible) or, single-objective with ``over: max``, when its worst so far
already exceeds the best finished trial's (the worst can only grow).  The study lives in
``OUT/study.db`` (Optuna's SQLite storage): run the command again to resume it; ``--fresh`` starts over.

Output: ``OUT/trials.csv``, ``OUT/report.md`` (baseline vs tuned per objective and per draw, history,
Pareto front), ``OUT/plots/``, and the tuned gains as a scenario overlay (``OUT/overlay.yaml`` or
``--overlay``): a partial parameters file, labelled TUNED, that ``./ehs experiment`` applies to the
scenario (``overlay:`` in a run) and ``ros2 run ... --params-file SCENARIO --params-file OVERLAY`` too.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import yaml

from ehs_core import jsonio
from ehs_core.files import find_config
from ehs_core.params import ConfigError

from . import sweep

TUNE_KEYS = {"trials", "seed", "sampler", "startup", "nominal", "baseline", "params", "objectives",
             "constraints", "prune_every"}
OVER = ("max", "mean", "median", "quantile")
TUNABLE_ROOTS = ("controller", "observer", "guard", "output", "trajectory", "excitation")


def aggregate(values, over: str, q: float = 0.9) -> float:
    """The robust aggregate of one metric over the set's runs (a failed run counts as +inf)."""
    v = np.asarray(values, float)
    if len(v) == 0:
        return math.inf
    if over == "max":
        return float(v.max())
    if not np.all(np.isfinite(v)):
        return math.inf
    if over == "mean":
        return float(v.mean())
    if over == "median":
        return float(np.median(v))
    return float(np.quantile(v, q))


class Space:
    """One searched gain: a float range (log or linear), an integer range or a list of choices."""

    def __init__(self, path: str, spec):
        where = f"tune.params.{path}"
        if path.split(".", 1)[0] not in TUNABLE_ROOTS:
            raise ConfigError(where, f"a tuned field is the controller's: it starts with one of {', '.join(TUNABLE_ROOTS)}")
        if not isinstance(spec, dict):
            raise ConfigError(where, "expected {low, high[, log: true][, int: true]} or {choices: [...]}")
        bad = set(spec) - {"low", "high", "log", "int", "choices"}
        if bad:
            raise ConfigError(f"{where}.{sorted(map(str, bad))[0]}", "unknown key; valid: low, high, log, int, choices")
        self.path = path
        self.choices = spec.get("choices")
        if self.choices is not None:
            if not isinstance(self.choices, list) or not self.choices:
                raise ConfigError(f"{where}.choices", "a non-empty list")
            sweep.check_values(f"{where}.choices", self.choices)
            return
        lo, hi = spec.get("low"), spec.get("high")
        if not sweep.finite_span(lo, hi) or not lo < hi:
            raise ConfigError(where, f"needs finite numbers low < high; got {lo!r}, {hi!r}")
        self.low, self.high = float(lo), float(hi)
        self.log, self.int = spec.get("log", False), spec.get("int", False)
        for k, v in (("log", self.log), ("int", self.int)):
            if not isinstance(v, bool):
                raise ConfigError(f"{where}.{k}", f"true or false; got {v!r}")
        if self.log and self.low <= 0:
            raise ConfigError(f"{where}.low", "a log range needs low > 0")

    def suggest(self, trial):
        if self.choices is not None:
            return trial.suggest_categorical(self.path, self.choices)
        if self.int:
            return trial.suggest_int(self.path, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.path, self.low, self.high, log=self.log)

    def contains(self, value) -> bool:
        if self.choices is not None:
            return value in self.choices
        return self.low <= value <= self.high


def _aggregate_spec(d, where: str, need_le: bool = False) -> dict:
    if not isinstance(d, dict) or "metric" not in d:
        raise ConfigError(where, "expected {metric: NAME, over: max|mean|median|quantile[, q: 0.9]}"
                                 + (", le: LIMIT" if need_le else ""))
    keys = {"metric", "over", "q"} | ({"le"} if need_le else set())
    bad = set(d) - keys
    if bad:
        raise ConfigError(f"{where}.{sorted(map(str, bad))[0]}", f"unknown key; valid: {', '.join(sorted(keys))}")
    if not isinstance(d["metric"], str) or d["metric"] not in sweep.METRICS:
        raise ConfigError(f"{where}.metric", f"unknown metric {d['metric']!r}; valid: {', '.join(sweep.METRICS)}")
    over = d.get("over", "max")
    if not isinstance(over, str) or over not in OVER:
        raise ConfigError(f"{where}.over", f"{over!r}; valid: {', '.join(OVER)}")
    q = d.get("q", 0.9)
    if not sweep.is_number(q) or not 0.0 < q < 1.0:
        raise ConfigError(f"{where}.q", f"a quantile in (0, 1); got {q!r}")
    out = {"metric": d["metric"], "over": over, "q": float(q)}
    if need_le:
        if not sweep.is_finite_number(d.get("le")):
            raise ConfigError(f"{where}.le", f"the limit, a finite number; got {d.get('le')!r}")
        out["le"] = float(d["le"])
    return out


def label(a: dict) -> str:
    over = f"q{a['q']:g}" if a["over"] == "quantile" else a["over"]
    return f"{over}({a['metric']})"


MAX_TRIALS = 10_000


def load_tune(path: str) -> dict:
    """A tuning study: the sweep's study with its ``tune`` section checked (ConfigError naming the key)."""
    st = sweep.load_study(path)
    if len(st["cases"]) != 1:
        raise ConfigError("study.cases", "a tuning study tunes one scenario: give exactly one case")
    if st["mode"] != "monte_carlo":
        raise ConfigError("study.mode", "a tuning study's set of plants is a Monte-Carlo one (mode: monte_carlo)")
    t = st.get("tune")
    if not isinstance(t, dict):
        raise ConfigError("study.tune", "a tuning study needs a 'tune' section (docs/tuning.md)")
    bad = set(t) - TUNE_KEYS
    if bad:
        raise ConfigError(f"study.tune.{sorted(map(str, bad))[0]}", f"unknown key; valid: {', '.join(sorted(TUNE_KEYS))}")
    if not isinstance(t.get("params"), dict) or not t["params"] or not all(isinstance(p, str) for p in t["params"]):
        raise ConfigError("study.tune.params", "the searched gains: {dotted.path: {low, high[, log]}}")
    spaces = [Space(p, s) for p, s in t["params"].items()]
    varied = {v.path for v in st["vary"]}
    for s in spaces:
        if s.path in varied:
            raise ConfigError(f"study.tune.params.{s.path}", "also in vary: a field is either drawn or tuned")
    objs = t.get("objectives") or [{"metric": "M_e", "over": "max"}]
    if not isinstance(objs, list):
        raise ConfigError("study.tune.objectives", "a list of {metric, over}")
    objs = [_aggregate_spec(o, f"study.tune.objectives[{i}]") for i, o in enumerate(objs)]
    cons = t.get("constraints") or []
    if not isinstance(cons, list):
        raise ConfigError("study.tune.constraints", "a list of {metric, over, le}")
    cons = [_aggregate_spec(c, f"study.tune.constraints[{i}]", need_le=True) for i, c in enumerate(cons)]
    sampler = t.get("sampler", "tpe" if len(objs) == 1 else "nsga2")
    if sampler not in ("tpe", "nsga2", "random"):
        raise ConfigError("study.tune.sampler", f"{sampler!r}; valid: tpe, nsga2, random")
    ints = {}
    # upper bounds a run here can reach: 10,000 trials of the shipped studies' size are days of CPU already
    for k, default, lo, hi in (("trials", 40, 1, MAX_TRIALS), ("seed", 0, 0, 2 ** 63 - 1),
                               ("startup", 10, 0, MAX_TRIALS), ("prune_every", 4, 1, sweep.MAX_POINTS)):
        v = t.get(k, default)
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            raise ConfigError(f"study.tune.{k}", f"an integer in [{lo}, {hi}]; got {v!r}")
        ints[k] = v
    flags = {}
    for k in ("nominal", "baseline"):
        v = t.get(k, True)
        if not isinstance(v, bool):
            raise ConfigError(f"study.tune.{k}", f"true or false; got {v!r}")
        flags[k] = v
    st["tune"] = {**ints, "sampler": sampler, **flags, "params": spaces, "objectives": objs, "constraints": cons}
    return st


class Problem:
    """The study's fixed part: the scenario document, the set of plants and the base (thesis) gains."""

    def __init__(self, st: dict):
        from ehs_runtime.scenario import scenario_from_doc
        self.st = st
        case = st["cases"][0]
        self.case = case.get("label", case["scenario"])
        self.scenario_file = str(find_config(case["scenario"]))
        self.doc = sweep.case_doc(case, "study.cases[0]")      # the draws' document: its overlay included
        base = scenario_from_doc(self.doc, self.scenario_file)
        self.base_gains = {s.path: sweep.base_value(base, s.path) for s in st["tune"]["params"]}
        draws = sweep.tasks(st)                       # the Monte-Carlo draws (values per point)
        self.draws = ([{"point": "nominal", "values": {}}] if st["tune"]["nominal"] else []) + \
                     [{"point": t["row"]["point"], "values": t["values"]} for t in draws]

    def tasks(self, gains: dict, lo: int, hi: int) -> list:
        out = []
        for d in self.draws[lo:hi]:
            out.append({"doc": self.doc, "values": {**d["values"], **gains}, "duration": self.st.get("duration"),
                        "row": {"case": self.case, "point": d["point"]}})
        return out

    def spec_hash(self) -> str:
        t = self.st["tune"]
        spec = {"scenario": self.doc, "draws": self.draws, "duration": self.st.get("duration"),
                "params": [vars(s) for s in t["params"]], "objectives": t["objectives"],
                "constraints": t["constraints"], "seed": t["seed"], "sampler": t["sampler"],
                "startup": t["startup"], "prune_every": t["prune_every"], "baseline": t["baseline"]}
        return hashlib.sha256(jsonio.dumps(spec).encode()).hexdigest()[:16]


def _failed(r: dict) -> bool:
    return bool(r.get("error")) or not math.isfinite(r.get("M_e", math.nan)) or r.get("safe_pct", 0.0) > 0.0


def _why_failed(r: dict) -> str:
    if r.get("error"):
        return r["error"]
    return "the guard engaged" if r.get("safe_pct", 0.0) > 0.0 else "no finite M_e"


def _metric_values(rows: list, metric: str) -> list:
    return [math.inf if _failed(r) else r[metric] for r in rows]


def _make_sampler(t: dict, seed: int):
    """The sampler of one trial, seeded with ``seed`` (the study's seed + the trial's index): a resumed
    study samples as the uninterrupted one.  TPE and NSGA-II read the trials' constraints (Optuna's
    constrained optimisation: a constraint value <= 0 is met)."""
    import optuna
    if t["sampler"] == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if t["sampler"] == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=t["startup"], multivariate=True)


def evaluate(problem: Problem, gains: dict, ex, best: float | None, log=print, report=None) -> dict:
    """Run ``gains`` on the set chunk by chunk: {rows, objectives, constraints, pruned, why}.  ``report``
    (one objective): called with (worst so far, runs so far) after each chunk (Optuna's intermediate
    values, which TPE reads for pruned trials)."""
    t = problem.st["tune"]
    objs, cons, n = t["objectives"], t["constraints"], len(problem.draws)
    rows = []
    single_max = len(objs) == 1 and objs[0]["over"] == "max"
    for lo in range(0, n, t["prune_every"]):
        rows += ex.map(sweep.run_point, problem.tasks(gains, lo, min(n, lo + t["prune_every"])))
        bad = [r for r in rows if _failed(r)]
        if bad and len(rows) < n:
            return {"rows": rows, "pruned": True, "why": f"draw {bad[0]['point']} failed ({_why_failed(bad[0])})"}
        if report is not None and single_max:
            report(aggregate(_metric_values(rows, objs[0]["metric"]), "max"), len(rows))
        if single_max and best is not None and len(rows) < n:
            worst = aggregate(_metric_values(rows, objs[0]["metric"]), "max")
            if worst > best:
                return {"rows": rows, "pruned": True,
                        "why": f"{label(objs[0])} already {worst:.4g} > best {best:.4g} after {len(rows)} of {n} runs"}
    values = [aggregate(_metric_values(rows, o["metric"]), o["over"], o["q"]) for o in objs]
    cvals = [aggregate(_metric_values(rows, c["metric"]), c["over"], c["q"]) - c["le"] for c in cons]
    nfail = sum(1 for r in rows if _failed(r))
    return {"rows": rows, "pruned": False, "values": values, "why": "",
            "constraints": {"failed runs": float(nfail), **{f"{label(c)} <= {c['le']:g}": v for c, v in zip(cons, cvals)}}}


def _slim(rows: list) -> list:
    keep = ("point", *sweep.METRICS, "digest", "error")
    return [{k: r.get(k) for k in keep} for r in rows]


def _feasible(fr) -> bool:
    return bool(fr.constraints) and all(c <= 0.0 for c in fr.constraints.values())


def run_study(st: dict, out: Path, trials: int | None, ex, fresh: bool = False, log=print):
    """Create or resume the Optuna study in ``out/study.db`` and run it to ``trials`` finished trials."""
    import optuna
    from optuna.trial import TrialState
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    t = st["tune"]
    problem = Problem(st)
    for s in t["params"]:
        if t["baseline"] and not s.contains(problem.base_gains[s.path]):
            raise ConfigError(f"study.tune.params.{s.path}", f"the scenario's own value {problem.base_gains[s.path]:g} "
                                                             "is outside the range: widen it or baseline: false")
    out.mkdir(parents=True, exist_ok=True)
    db = out / "study.db"
    if fresh and db.exists():
        db.unlink()
    storage = f"sqlite:///{db}"
    directions = ["minimize"] * len(t["objectives"])
    study = optuna.create_study(study_name=st["name"], storage=storage, directions=directions, load_if_exists=True)
    h = problem.spec_hash()
    if study.user_attrs.get("spec") not in (None, h):
        raise ConfigError("study", f"{db} holds a study made from another specification (scenario, set, space, "
                                   "objectives or seed changed): --fresh to start it again, or another --out")
    study.set_user_attr("spec", h)
    if "created" not in study.user_attrs:           # the overlay's provenance: where the trials came from
        from ehs_record.bagio import git_commit
        study.set_user_attr("created", {"date": datetime.now(timezone.utc).strftime("%Y-%m-%d"),
                                        "commit": git_commit(mark_dirty=True) or "unknown"})
    for fr in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(fr.number, state=TrialState.FAIL)        # cut by an interruption: run again
        log(f"ehs tune: trial {fr.number} was interrupted: run again")
    target = trials if trials is not None else t["trials"]

    def finished():
        return [fr for fr in study.get_trials(deepcopy=False) if fr.state in (TrialState.COMPLETE, TrialState.PRUNED)]

    if t["baseline"] and not any(fr.user_attrs.get("baseline") for fr in finished()) and \
            not study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        study.enqueue_trial({s.path: problem.base_gains[s.path] for s in t["params"]}, user_attrs={"baseline": True})
    while len(finished()) < target:
        done = finished()
        study.sampler = _make_sampler(t, t["seed"] + len(done))
        trial = study.ask()
        gains = {s.path: s.suggest(trial) for s in t["params"]}
        best = None
        if len(t["objectives"]) == 1:
            fin = [fr.values[0] for fr in done if fr.state == TrialState.COMPLETE and _feasible(fr)]
            best = min(fin) if fin else None
        t0 = time.perf_counter()
        r = evaluate(problem, gains, ex, best, log,
                     (lambda v, k: trial.report(v, k)) if len(t["objectives"]) == 1 else None)
        trial.set_user_attr("runs", _slim(r["rows"]))
        trial.set_user_attr("seconds", time.perf_counter() - t0)
        if r["pruned"]:
            trial.set_constraint("failed runs", 1.0)            # never a candidate
            trial.set_user_attr("why", r["why"])
            study.tell(trial, state=TrialState.PRUNED)
            log(f"  trial {trial.number:3d} pruned: {r['why']}")
            continue
        for k, v in r["constraints"].items():
            trial.set_constraint(k, v)
        study.tell(trial, r["values"])
        feas = all(c <= 0 for c in r["constraints"].values())
        log(f"  trial {trial.number:3d} " + "  ".join(f"{label(o)} {v:.4g}" for o, v in zip(t["objectives"], r["values"]))
            + ("" if feas else "  (infeasible)") + (" [baseline]" if trial.user_attrs.get("baseline") else ""))
    return study, problem


def best_trial(study, t: dict, pick: int | None = None):
    """The tuned trial: ``pick`` if given, else the feasible complete trial best in the first objective
    (for a Pareto front: its member lowest in the first objective)."""
    from optuna.trial import TrialState
    done = [fr for fr in study.get_trials(deepcopy=False) if fr.state == TrialState.COMPLETE]
    if pick is not None:
        m = [fr for fr in done if fr.number == pick]
        if not m:
            raise ConfigError("--pick", f"no complete trial {pick}")
        return m[0]
    feas = [fr for fr in done if _feasible(fr)]
    if not feas:
        return None
    if len(t["objectives"]) > 1:
        front = pareto(feas)
        return min(front, key=lambda fr: tuple(fr.values))
    return min(feas, key=lambda fr: (fr.values[0], fr.number))


def pareto(trials: list) -> list:
    """The non-dominated trials (all objectives minimised)."""
    out = []
    for a in trials:
        if not any(all(x <= y for x, y in zip(b.values, a.values)) and b.values != a.values for b in trials):
            out.append(a)
    return sorted(out, key=lambda fr: fr.values[0])


def _aggregate_of(fr, spec: dict) -> float:
    """An aggregate (objective or constraint spec) of a trial, from its stored runs."""
    return aggregate(_metric_values(fr.user_attrs.get("runs") or [], spec["metric"]), spec["over"], spec["q"])


def nominal_metrics(fr) -> dict | None:
    runs = fr.user_attrs.get("runs") or []
    return next((r for r in runs if r["point"] == "nominal"), None)


def write_overlay(path: Path, st: dict, problem: Problem, fr, study_db: Path, baseline, created: dict) -> None:
    """The tuned gains as a partial parameters file labelled TUNED (with the study's provenance: the date
    and commit the study was started at)."""
    doc: dict = {"/**": {"ros__parameters": {"run": {}}}}
    for p, v in fr.params.items():
        sweep.set_field(doc, p, v)
    run = doc.setdefault("/**", {}).setdefault("ros__parameters", {}).setdefault("run", {})
    base_name = (problem.doc.get("/**", {}).get("ros__parameters", {}).get("run", {}) or {}).get("name", problem.case)
    run["name"] = f"{base_name}_tuned"
    t = st["tune"]
    nom = nominal_metrics(fr)
    bnom = nominal_metrics(baseline) if baseline is not None else None
    lines = [f"# TUNED gains - NOT the thesis's: ./ehs tune {st.get('file', st['name'])}, trial {fr.number} of study "
             f"'{st['name']}'",
             f"# ({study_db}), started {created.get('date', '?')} at commit {created.get('commit', '?')}.",
             f"# An overlay of {Path(problem.scenario_file).name}: apply it on top (./ehs experiment 'overlay:', or",
             "#   ros2 run ... --params-file SCENARIO --params-file THIS).",
             f"# The set: {len(problem.draws)} plants ({'the nominal + ' if t['nominal'] else ''}{st['samples']} draws "
             f"of {', '.join(v.path for v in st['vary']) or 'nothing'}, seed {st['seed']}).",
             "# Objectives and constraints over the set, tuned (thesis gains):"]
    for i, o in enumerate(t["objectives"]):
        b = f" ({baseline.values[i]:.6g})" if baseline is not None and baseline.values else ""
        lines.append(f"#   {label(o)} = {fr.values[i]:.6g}{b}")
    for c in t["constraints"]:
        b = f" ({_aggregate_of(baseline, c):.6g})" if baseline is not None else ""
        lines.append(f"#   {label(c)} = {_aggregate_of(fr, c):.6g}{b}, required <= {c['le']:g}")
    if nom:
        lines.append(f"# On the nominal plant: M_e {nom['M_e']:.6g} deg"
                     + (f" (thesis gains {bnom['M_e']:.6g})" if bnom else "") + f", digest {nom['digest']}.")
    lines.append("# The thesis's gains: " + ", ".join(f"{p.split('.')[-1]} {v:g}" for p, v in problem.base_gains.items()))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n" + yaml.safe_dump(doc, sort_keys=False))


def write_report(st: dict, study, problem: Problem, out: Path, chosen, baseline, wall: float, where: str) -> dict:
    from optuna.trial import TrialState
    t = st["tune"]
    trials = study.get_trials(deepcopy=False)
    cols = ["number", "state", "baseline", *[s.path for s in t["params"]], *[label(o) for o in t["objectives"]],
            "feasible", "nominal_M_e", "seconds", "why"]
    with open(out / "trials.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for fr in trials:
            nom = nominal_metrics(fr)
            w.writerow({"number": fr.number, "state": fr.state.name, "baseline": bool(fr.user_attrs.get("baseline")),
                        **fr.params, **({label(o): v for o, v in zip(t["objectives"], fr.values)} if fr.values else {}),
                        "feasible": _feasible(fr) if fr.state == TrialState.COMPLETE else "",
                        "nominal_M_e": nom["M_e"] if nom else "", "seconds": fr.user_attrs.get("seconds", ""),
                        "why": fr.user_attrs.get("why", "")})
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    (out / "plots").mkdir(exist_ok=True)
    comp = [fr for fr in trials if fr.state == TrialState.COMPLETE]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if len(t["objectives"]) == 1:
        xs = [fr.number for fr in comp]
        ys = [fr.values[0] for fr in comp]
        ax.semilogy(xs, ys, "o", ms=4, label="complete")
        run_best, b = [], math.inf
        for fr in comp:
            if _feasible(fr):
                b = min(b, fr.values[0])
            run_best.append(b)
        ax.semilogy(xs, run_best, "-", label="best feasible so far")
        if baseline is not None:
            ax.axhline(baseline.values[0], color="k", ls="--", label="thesis gains")
        ax.set_xlabel("trial")
        ax.set_ylabel(label(t["objectives"][0]))
    else:
        feas = [fr for fr in comp if _feasible(fr)]
        ax.plot([fr.values[0] for fr in feas], [fr.values[1] for fr in feas], "o", ms=4, alpha=0.5, label="feasible")
        fr_ = pareto(feas)
        ax.plot([fr.values[0] for fr in fr_], [fr.values[1] for fr in fr_], "-o", ms=5, label="Pareto front")
        if baseline is not None:
            ax.plot([baseline.values[0]], [baseline.values[1]], "k*", ms=12, label="thesis gains")
        ax.set_xscale("log")
        ax.set_xlabel(label(t["objectives"][0]))
        ax.set_ylabel(label(t["objectives"][1]))
    ax.legend()
    ax.set_title(st["title"])
    fig.tight_layout()
    fig.savefig(out / "plots" / "history.png", dpi=110)
    plt.close(fig)
    n_pruned = sum(1 for fr in trials if fr.state == TrialState.PRUNED)
    runs = sum(len(fr.user_attrs.get("runs") or []) for fr in trials)
    L = [f"# {st['title']}", "",
         f"Tuned with Optuna ({t['sampler']}, seed {t['seed']}): {len(comp)} complete and {n_pruned} pruned trials, "
         f"{runs} offline runs of {Path(problem.scenario_file).name} on a set of {len(problem.draws)} plants; "
         f"this invocation {wall:.1f} s on {where}.", "",
         "**TUNED gains are not the thesis's.**", ""]
    summary = {"complete": len(comp), "pruned": n_pruned, "runs": runs, "chosen": None, "baseline": None}
    if chosen is None:
        L.append("No feasible trial: nothing to write.")
    else:
        cons = t["constraints"]
        head = "| | " + " | ".join(label(o) for o in t["objectives"]) + "".join(
            f" | {label(c)} (<= {c['le']:g})" for c in cons) + " | nominal M_e | " + \
            " | ".join(s.path.split(".")[-1] for s in t["params"]) + " |"
        L += [head, "|---|" + "---:|" * (len(t["objectives"]) + len(cons) + 1 + len(t["params"]))]
        shown = ([(f"thesis gains (trial {baseline.number})", baseline)] if baseline is not None else []) + \
            [(f"tuned (trial {chosen.number})", chosen)]
        for name, fr in shown:
            nom = nominal_metrics(fr)
            cells = [f"{v:.4f}" for v in fr.values] + [f"{_aggregate_of(fr, c):.4g}" for c in cons] + \
                [f"{nom['M_e']:.4f}" if nom else "-"] + \
                [f"{fr.params[s.path]:.4g}" for s in t["params"]]
            L.append(f"| {name} | " + " | ".join(cells) + " |")
        summary["chosen"] = {"number": chosen.number, "values": list(chosen.values), "params": dict(chosen.params),
                             "nominal": nominal_metrics(chosen)}
        if baseline is not None:
            summary["baseline"] = {"number": baseline.number, "values": list(baseline.values),
                                   "params": dict(baseline.params), "nominal": nominal_metrics(baseline)}
        if baseline is not None and len(t["objectives"]) == 1:
            L += ["", "Per plant of the set, M_e [deg]:", "", "| plant | thesis gains | tuned |", "|---|---:|---:|"]
            b = {r["point"]: r for r in baseline.user_attrs["runs"]}
            for r in chosen.user_attrs["runs"]:
                L.append(f"| {r['point']} | {b[r['point']]['M_e']:.4f} | {r['M_e']:.4f} |")
        if len(t["objectives"]) > 1:
            front = pareto([fr for fr in comp if _feasible(fr)])
            L += ["", "## Pareto front", "", "| trial | " + " | ".join(label(o) for o in t["objectives"]) + " |",
                  "|---:|" + "---:|" * len(t["objectives"])]
            for fr in front:
                L.append(f"| {fr.number} | " + " | ".join(f"{v:.4g}" for v in fr.values) + " |")
    L += ["", "![history](plots/history.png)", ""]
    (out / "report.md").write_text("\n".join(L) + "\n")
    return summary


def main(argv=None) -> int:
    from . import workers as W
    ap = argparse.ArgumentParser(prog="ehs tune", description=__doc__.split("\n\n")[0])
    ap.add_argument("study", help="tuning study file (config/studies/...)")
    ap.add_argument("--trials", type=int, default=None, help="finished trials in all (default: the study's)")
    ap.add_argument("--out", default="", help="study folder (default: runs/tune_NAME); its study.db resumes")
    ap.add_argument("--overlay", default="", help="where the tuned overlay goes (default: OUT/overlay.yaml)")
    ap.add_argument("--pick", type=int, default=None, help="write this trial's gains instead of the best")
    W.add_options(ap, "trials' runs")
    ap.add_argument("--fresh", action="store_true", help="start the study again (deletes OUT/study.db)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    try:
        import optuna  # noqa: F401
    except ImportError:
        print("ehs tune: needs Optuna: pip install 'optuna==5.1.0' (scripts/requirements-wheels.lock has it; "
              "./ehs setup installs it)", file=sys.stderr)
        return 2
    try:
        st = load_tune(a.study)
        st["file"] = a.study
    except ConfigError as e:
        print(f"ehs tune: {e}", file=sys.stderr)
        return 2
    out = Path(a.out or f"runs/tune_{st['name']}")
    t0 = time.perf_counter()
    try:
        ex = W.make(a.workers, a.interpreter, a.ray)
    except RuntimeError as e:
        print(f"ehs tune: {e}", file=sys.stderr)
        return 2
    log = (lambda s: print(s, file=sys.stderr)) if a.json else print
    try:
        log(f"ehs tune: {st['name']} on {ex.name}, study {out / 'study.db'}")
        study, problem = run_study(st, out, a.trials, ex, a.fresh, log)
        chosen = best_trial(study, st["tune"], a.pick)
    except ConfigError as e:
        print(f"ehs tune: {e}", file=sys.stderr)
        return 2
    except Exception as e:                  # noqa: BLE001 - a lost worker or cluster: the study is kept
        print(f"ehs tune: a run failed ({type(e).__name__}: {str(e)[-1500:]}); the finished trials are kept in "
              f"{out / 'study.db'}: the same command resumes the study", file=sys.stderr)
        return 1
    finally:
        ex.close()
    wall = time.perf_counter() - t0
    base = next((fr for fr in study.get_trials(deepcopy=False) if fr.user_attrs.get("baseline") and fr.values), None)
    summary = write_report(st, study, problem, out, chosen, base, wall, ex.name)
    if chosen is not None:
        ov = Path(a.overlay or out / "overlay.yaml")
        write_overlay(ov, st, problem, chosen, out / "study.db", base, study.user_attrs.get("created", {}))
        summary["overlay"] = str(ov)
    if a.json:
        print(json.dumps(json.loads(jsonio.dumps(summary)), indent=1))
    else:
        print(f"{summary['complete']} complete, {summary['pruned']} pruned trials in {wall:.1f} s: {out}/report.md")
        if chosen is None:
            print("  no feasible trial")
            return 1
        for name, s in (("thesis gains", summary["baseline"]), ("tuned", summary["chosen"])):
            if s:
                nom = s["nominal"]
                print(f"  {name:13s} trial {s['number']:3d}: " + "  ".join(
                    f"{label(o)} {v:.4f}" for o, v in zip(st["tune"]["objectives"], s["values"]))
                    + (f"  nominal M_e {nom['M_e']:.4f}" if nom else ""))
        print(f"  overlay: {summary['overlay']}")
    return 0 if chosen is not None else 1


if __name__ == "__main__":
    raise SystemExit(main())
