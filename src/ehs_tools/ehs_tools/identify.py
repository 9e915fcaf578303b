"""Identify the bench's model from its bags: a named parameter set with its provenance (issue 19).

    ./ehs identify BAG... --out config/plants/NAME.yaml [--validate BAG...] [--prior eha_bench_derived]
                   [--report DIR] [--fix tau1,tau2] [--skip 1.0] [--load-mass KG --drum-radius M] [--json]

Reads the command, the angle and both pressures of every bag (any ehs bag: the simulator's, the
bridge's, a ``ros2 bag record`` of the graph), estimates the parameters of (2.9)-(2.14) and the
drive's dead band (ehs_tools.ident: equation error, then output error by multiple shooting), and
writes

* ``--out``: a parameter set (``model``, ``params`` as every set in config/plants, selectable with
  ``param_set: NAME``) with an ``identified`` block: the bags and their sha256, date, git commit,
  every estimate with its 95 % interval and whether the data identified it, the values that were
  fixed, the validation figures;
* ``--report``: report.md, report.json and plots/ (the validation records measured vs simulated
  with the identified model and with the prior set).

Validation: each ``--validate`` bag (records the fit did not see) is re-run in closed loop with
the identified plant - its own scenario (stored in the bag) with the identified parameters in
place of the plant's - and compared with what was measured: the fit figure
NRMSE = 100 (1 - |y - y_sim| / |y - mean(y)|) per channel.  A bag without its scenario is simulated
in open loop from its first sample (an integrating actuator drifts there: read the figure with that).

docs/identification.md explains the method, the experiments to record and how to read the report.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from ehs_core import jsonio
from ehs_core.files import load_param_set
from ehs_core.params import ConfigError
from ehs_record import bagio

from . import ident

GRAVITY = ident.GRAVITY


class IdentifyError(Exception):
    pass


def bag_sha256(path: Path) -> str:
    """sha256 over the bag's files (names and bytes, in name order)."""
    h = hashlib.sha256()
    for f in sorted(p for p in Path(path).rglob("*") if p.is_file()):
        h.update(f.relative_to(path).as_posix().encode())
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def _declared_load(meta: dict) -> tuple:
    """(m_load, r_drum, load_sign) as the bag's run declared them (a simulated plant's parameters),
    or None."""
    p = meta.get("ehs.parameters")
    try:
        tp = p["plant"]["true"]["params"]
        return float(tp["m_load"]), float(tp["r_drum"]), float(tp["load_sign"])
    except (KeyError, TypeError, ValueError):
        return None


MODEL_OF_MODE = {0: "valve", 1: "eha"}         # ehs_msgs/ActuatorCommand.mode -> the plant model it drives


def bag_model(run) -> tuple:
    """(model, how it is known) of the plant a bag recorded: its scenario's model type where the bag stores
    its parameters (an ehs bag), else the mode of its commands (valve voltage or pump speed: any bag of the
    graph, a stock ``ros2 bag record`` too); (None, "") when it holds neither."""
    p = run.metadata.get("ehs.parameters")
    if isinstance(p, dict):
        for path in (("plant", "true", "type"), ("plant", "nominal", "type"), ("controller", "nominal", "type")):
            v = p
            for key in path:
                v = v.get(key) if isinstance(v, dict) else None
            if isinstance(v, str):
                return v, f"its scenario's model ({'.'.join(path)})"
    modes = {MODEL_OF_MODE.get(m) for m in run.command_modes}
    if len(modes) == 1 and None not in modes:
        kind = modes.pop()
        return kind, f"its commands' mode ({'pump speed' if kind == 'eha' else 'valve voltage'} on ehs/command)"
    return None, ""


def left_out(x: dict) -> str:
    """What records_from_bag left out of a bag (its ``excluded`` entry), for the log and the report."""
    why = " (" + "; ".join(f"{n} x {r}" for r, n in x["safe_reasons"].items()) + ")" if x["safe_reasons"] else ""
    return (f"{x['safe_state']} samples answered in the safe state{why}, {x['invalid_or_missing']} without valid "
            f"sensors; {x['usable']} of {x['after_skip']} used")


def records_from_bag(path: str, skip: float, min_len: int, model: str | None = None, excluded: dict | None = None) -> list:
    """The bag's contiguous stretches of samples with a command and valid sensors, after ``skip`` s.
    ``model``: the plant the fit assumes - a bag of another plant is an IdentifyError naming both.  The
    samples left out go to ``excluded[path]``: those the controller answered in its safe state (the
    guard or the actuator had latched: their command is not what the plant got), by reason, and those
    without valid sensors (issue 30: a bag recorded while the guard tripped was fitted on what was left
    without a word about it)."""
    run = bagio.read_run(path)
    if model is not None:
        kind, how = bag_model(run)
        if kind is not None and kind != model:
            raise IdentifyError(f"{path}: a bag of the {kind} plant ({how}), not of the {model} model that "
                                f"--model {model} fits")
    dt = run.dt
    u = dict(zip(run.k, run.u))
    safe = dict(zip(run.k, run.safe))
    after = [k for k in run.k if k * dt >= skip]
    unsafe = [k for k in after if safe[k]]
    ks = [k for k in after if k in run.sensors and not safe[k]
          and all(math.isfinite(v) for v in run.sensors[k]) and math.isfinite(u[k])]
    if excluded is not None:
        excluded[str(path)] = {"samples": len(run.k), "after_skip": len(after), "usable": len(ks),
                               "safe_state": len(unsafe), "safe_reasons": dict(run.safe_reasons),
                               "invalid_or_missing": len(after) - len(unsafe) - len(ks)}
    pieces = ident.contiguous(ks, min_len)
    if not pieces:
        why = (f"; {len(unsafe)} were answered in the safe state ("
               + "; ".join(f"{n} x {r}" for r, n in sorted(run.safe_reasons.items(), key=lambda x: -x[1])[:3]) + ")"
               if unsafe else "")
        raise IdentifyError(f"{path}: no stretch of {min_len} consecutive samples with a command and valid sensors "
                            f"after {skip:g} s (samples: {len(run.k)}, usable: {len(ks)}{why})")
    sha = bag_sha256(Path(path))
    out = []
    for i, (a, b) in enumerate(pieces):
        kk = ks[a:b]
        name = run.label if len(pieces) == 1 else f"{run.label}#{i}"
        out.append(ident.Record(name, dt, np.array([u[k] for k in kk]),
                                np.array([run.sensors[k][0] for k in kk]), np.array([run.sensors[k][1] for k in kk]),
                                np.array([run.sensors[k][2] for k in kk]), source=str(path), sha256=sha,
                                scenario_yaml=run.metadata.get("ehs.scenario_yaml", ""),
                                meta={"k0": kk[0], "load": _declared_load(run.metadata)}))
    return out


# ----------------------------------------------------------------------------- the parameter set
def fit_ratio(res: ident.Result) -> dict:
    """The last stage's residual rms over the records' noise, per channel (1 = the model explains the
    records down to their noise)."""
    rms = res.stages[-1].rms
    return {"angle": rms["angle"] / res.sigma[0], "pressure": 0.5 * (rms["p1"] + rms["p2"]) / res.sigma[1]}


# A fit whose residual is above this many times the records' noise (on any channel) is not identified.  The
# right model at its global minimum leaves ~1x (the committed eha_identified fit: 0.95x angle, 0.61x pressure);
# the shipped experiments' fit converged (issue 30) to a minimum with beta_e +37 % and J +8.5 % off that left
# 2.2x on the angle with intervals of +-0.4 %.  It was 3.0 before 2026-12-25, which let that fit through.
MAX_FIT_RATIO = 1.5


def judge(res: ident.Result, rel_ci: float = 0.05, min_excitation: float = 0.3,
          max_fit_ratio: float = MAX_FIT_RATIO) -> dict:
    """Per parameter: identified or not, and why not.  Three checks, each of which alone has been seen
    to pass on records that cannot tell (docs/identification.md): the output-error interval (it is
    local: at a wrong optimum it can be narrow), the records' excitation of the parameter (the
    equation-error regressions' relative standard errors, the acceleration's signal-to-noise ratio, the
    share of samples on the friction knee and across the dead band: ident.equation_error), and the
    search bounds.  Above all of them: a fit that leaves residuals of more than ``max_fit_ratio`` times
    the records' noise has found a local minimum or misses dynamics, and nothing of it is identified."""
    last = res.stages[-1]
    weak_members = {}
    for ratio, comp in last.weak:
        for k, w in comp.items():
            if abs(w) >= 0.5:
                weak_members[k] = ratio
    ratio = fit_ratio(res)
    units, docs = res.units, res.docs
    out = {}
    for k in res.free:
        v, se = res.theta[k], res.se[k]
        half = 1.96 * se
        why = []
        if not last.converged:
            why.append(f"the fit stopped at its evaluation budget ({last.nfev} evaluations) before any convergence "
                       f"criterion (ftol {last.tolerances['ftol']:g}, xtol {last.tolerances['xtol']:g}, gtol "
                       f"{last.tolerances['gtol']:g}): not a minimum - raise --max-nfev")
        if max(ratio.values()) > max_fit_ratio:
            ch = max(ratio, key=ratio.get)
            why.append(f"the fit leaves {ratio[ch]:.1f}x the noise on the {ch}: a local minimum or dynamics the "
                       f"model lacks - no estimate of this fit is to be trusted")
        if k in last.at_bound:
            why.append("at its lower bound: the records show none" if v == 0.0 else "at a bound of the search")
        if abs(v) <= half:
            why.append("consistent with zero (its 95 % interval contains 0): the records show none")
        elif half / abs(v) > rel_ci:
            why.append(f"95 % interval +-{100 * half / abs(v):.0f} %")
        ex = res.equation_error.excitation.get(k, math.inf)
        if ex < min_excitation:
            why.append(f"the records hardly excite it (excitation {ex:.2f} < {min_excitation:g})")
        caution = ""
        if k in weak_members:
            others = sorted({kk for _r, comp in last.weak if k in comp for kk in comp if kk != k})
            caution = (f"moves with {', '.join(others)} in a direction the records barely separate (eigenvalue "
                       f"ratio {weak_members[k]:.1e}): a model error shifts them together")
        out[k] = {"value": v, "ci95": half, "unit": units[k], "doc": docs[k], "excitation": ex,
                  "identified": not why, "why_not": "; ".join(why), "caution": caution}
    return out


def validate(rec: ident.Record, theta: dict, prior_name: str, fx, load: tuple) -> dict:
    """Closed-loop replay of the record's own scenario with the identified plant (or open loop), beside
    the same with the prior set."""
    out = {}
    mode = "closed-loop replay of the bag's scenario"
    prior_theta = fx.prior_theta(load)
    for name, th in (("identified", theta), ("prior", prior_theta)):
        sim = _replay(rec, fx.plant_overrides(fx.param_set_values(th, load), load), th["dead_band"], prior_name) \
            if rec.scenario_yaml else None
        if sim is None:
            mode = "open loop from the first sample (no usable scenario in the bag)"
            sim = _open_loop(rec, th, fx)
        out[name] = sim
    fig = {name: {ch: ident.nrmse_fit(getattr(rec, ch), sim[ch]) for ch in ("angle", "p1", "p2")}
           for name, sim in out.items()}
    return {"record": rec.name, "bag": rec.source, "sha256": rec.sha256, "mode": mode, "nrmse": fig,
            "series": out}


def _replay(rec: ident.Record, plant_params: dict, dead_band: float, prior_name: str) -> dict | None:
    from ehs_runtime.runners import run
    from ehs_runtime.scenario import scenario_from_doc
    doc = yaml.safe_load(rec.scenario_yaml)
    try:
        plant = doc["ehs_plant"]["ros__parameters"]["plant"]
    except (KeyError, TypeError):
        return None
    plant["param_set"] = prior_name
    plant["params"] = dict(plant_params)
    plant["dead_band"] = float(dead_band)
    plant.pop("dead_band_end", None)
    try:
        log = run(scenario_from_doc(doc, f"{rec.source} (replay)"))
    except ConfigError:
        return None
    k0 = rec.meta.get("k0", 0)
    sl = slice(k0, k0 + rec.n)
    out = {"angle": np.array(log.y)[sl], "p1": np.array(log.p1)[sl], "p2": np.array(log.p2)[sl]}
    if len(out["angle"]) != rec.n:
        return None
    return out


def _open_loop(rec: ident.Record, theta: dict, fx) -> dict:
    s = ident.smooth(rec, 31)
    x0 = [np.array([c]) for c in fx.x0_from(s, 0)]
    out, _ = ident.simulate(x0, rec.u[None, :-1], rec.dt, theta, fx, fx.substeps)
    return {"angle": out[0, 0], "p1": out[1, 0], "p2": out[2, 0]}


# ----------------------------------------------------------------------------- report
def plot_validation(v: dict, rec: ident.Record, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.arange(rec.n) * rec.dt
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for ax, ch, scale, unit in zip(axes, ("angle", "p1", "p2"), (180 / math.pi, 1e-6, 1e-6), ("deg", "MPa", "MPa")):
        ax.plot(t, getattr(rec, ch) * scale, "k", lw=0.8, label="measured")
        ax.plot(t, v["series"]["identified"][ch] * scale, "C0", lw=0.8,
                label=f"identified model (fit {v['nrmse']['identified'][ch]:.1f} %)")
        ax.plot(t, v["series"]["prior"][ch] * scale, "C3", lw=0.6, alpha=0.7,
                label=f"prior set (fit {v['nrmse']['prior'][ch]:.1f} %)")
        ax.set_ylabel(f"{ch} [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s] (from the record's first usable sample)")
    fig.suptitle(f"validation: {rec.name} ({v['mode']})")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# The parameters a set must have identified to be headed IDENTIFIED (issue 30): what the controllers'
# nominal models and the dead-zone compensation read.  The Stribeck slopes, the gravity torque and the
# displacement are reported as the others, but a set does not stand or fall by them.
CORE = {"eha": ("J", "B", "A_f", "C_t", "beta_e", "dead_band", "motor_tc"),
        "valve": ("J", "B", "tau_c", "beta_e", "C_t", "k_t")}


def verdict(kind: str, judged: dict) -> tuple:
    """("IDENTIFIED" | "NOT IDENTIFIED", {core parameter: why not}) of a fit's judged estimates: identified
    when every core parameter the fit estimated is (a parameter held fixed is not the fit's to vouch for)."""
    missing = {k: judged[k]["why_not"] for k in CORE[kind] if k in judged and not judged[k]["identified"]}
    return ("NOT IDENTIFIED" if missing else "IDENTIFIED"), missing


def write_outputs(out: Path, report: Path, name: str, res: ident.Result, prior_name: str, fx, load: tuple,
                  recs: list, vals: list, judged: dict, excluded: dict | None = None) -> dict:
    params = fx.param_set_values(res.theta, load)
    head, missing = verdict(fx.kind, judged)
    last = res.stages[-1]
    m, r, sign = load
    bags = {}
    for rc in recs:
        b = bags.setdefault(rc.source, {"path": rc.source, "sha256": rc.sha256, "samples": 0})
        b["samples"] += rc.n
    est = {}
    for k, j in judged.items():
        key = {"J": "J_total", "tau_g": "tau_gravity"}.get(k, k) if fx.kind == "eha" else k
        est[key] = dict(j)
    identified = {
        "verdict": head,
        "core": [k for k in CORE[fx.kind] if k in judged],
        "core_not_identified": missing,
        "tool": "ehs identify (docs/identification.md)", "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "git_commit": bagio.git_commit(mark_dirty=True), "prior": prior_name,
        "model": {"eha": "eha (2.9)-(2.14) + drive dead band", "valve": "valve (2.1)-(2.6) + valve dead band"}[fx.kind]
        + (" and lag (--motor-lag)" if fx.lag else ""),
        "bags": list(bags.values()),
        "excluded": excluded or {},
        "declared_load": ({"m_load": m, "r_drum": r, "load_sign": sign, "J_A": "J_total - m_load r_drum^2",
                           "m_load_from_tau_gravity": (res.theta["tau_g"] / (sign * GRAVITY * r)) if r > 0 else None}
                          if fx.kind == "eha" else None),
        "estimates": est,
        "not_identified": sorted(k for k, j in judged.items() if not j["identified"]),
        "fixed": res.fixed,
        "drive": {"dead_band": res.theta["dead_band"], "unit": fx.units["dead_band"],
                  "use": "output.dead_zone: fixed with output.dead_band (docs/deadzone.md); plant.dead_band in a "
                         "simulation of this bench"},
        "fit": {"segments": [s.n_segments for s in res.stages], "cost": last.cost, "status": last.status,
                "converged": last.converged,
                "stages": [{"segments": s.n_segments, "evaluations": s.nfev, "cost": s.cost,
                            "stopped_by": s.stopped_by, "converged": s.converged, "tolerances": s.tolerances}
                           for s in res.stages],
                "residual_rms": last.rms, "noise": {"angle": res.sigma[0], "pressure": res.sigma[1]},
                "residual_over_noise": fit_ratio(res),
                "weights": {"angle": res.weights[0], "pressure": res.weights[1]},
                "condition": last.condition,
                "weak_directions": [{"eigenvalue_ratio": a, "parameters": c} for a, c in last.weak],
                "correlations_above_0.9": {f"{a}/{b}": c for (a, b), c in last.correlation.items()},
                "equation_error": {"theta": res.equation_error.theta, "torque_rms": res.equation_error.torque_rms,
                                   "flow_rms": res.equation_error.flow_rms}},
        "validation": [{"record": v["record"], "bag": v["bag"], "sha256": v["sha256"], "mode": v["mode"],
                        "nrmse_percent": v["nrmse"]} for v in vals],
    }
    doc = {"model": fx.kind,
           "source": f"identified by ./ehs identify from {len(bags)} bag(s) on {identified['date'][:10]} "
                     f"(prior {prior_name}; see 'identified')",
           "params": params, "identified": json.loads(jsonio.dumps(identified))}
    out.parent.mkdir(parents=True, exist_ok=True)
    if missing:
        header = (f"# {name}: NOT IDENTIFIED - ./ehs identify (docs/identification.md) could not identify "
                  f"{', '.join(missing)} from these bags.\n"
                  f"# param_set: {name} refuses it unless the section says accept_unidentified: true.  The reasons, "
                  f"the intervals and the validation: 'identified' below.\n")
    else:
        header = (f"# {name}: IDENTIFIED by ./ehs identify (docs/identification.md) - select it with param_set: "
                  f"{name}.\n# Provenance, intervals, what the data could not identify and the validation: "
                  f"'identified' below.\n")
    out.write_text(header + yaml.safe_dump(doc, sort_keys=False, width=110))
    report.mkdir(parents=True, exist_ok=True)
    for v in vals:
        plot_validation(v, v["rec"], report / "plots" / f"validation_{v['rec'].name}.png")
    summary = {"param_set": str(out), "params": params, "identified": identified}
    (report / "report.json").write_text(jsonio.dumps(summary, indent=1))
    (report / "report.md").write_text(report_md(name, out, identified, params))
    return summary


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def report_md(name: str, out: Path, idf: dict, params: dict) -> str:
    miss = idf["core_not_identified"]
    if miss:
        verdict_line = (f"**NOT IDENTIFIED**: " + "; ".join(f"{k}: {w}" for k, w in miss.items())
                        + f".  `param_set: {name}` refuses this set unless the section says `accept_unidentified: true`.")
    else:
        verdict_line = f"**IDENTIFIED**: every core parameter ({', '.join(idf['core'])})."
    L = [f"# Identification: {name}", "", verdict_line, "",
         f"Parameter set: `{out}` (select it with `param_set: {name}`).  Prior (the fixed geometry and the "
         f"start): `{idf['prior']}`.  {idf['date']}, commit {idf['git_commit'][:10] or 'unknown'}.", "",
         "## Data", "", "| bag | sha256 | samples used |", "|---|---|---|"]
    L += [f"| `{b['path']}` | `{b['sha256'][:16]}` | {b['samples']} |" for b in idf["bags"]]
    for path, x in idf.get("excluded", {}).items():
        if x["safe_state"] or x["invalid_or_missing"]:
            L.append("")
            L.append(f"Left out of `{path}`: {left_out(x)}.")
    L += ["", "## Estimates", "",
          "95 % intervals from the output-error fit's Jacobian (s^2 (J^T J)^-1, the segments' initial states "
          "included).  They hold for this model structure; they do not contain the bias of a wrong structure "
          "or of a local minimum (docs/identification.md, 'Reading the report').", "",
          "| parameter | estimate | 95 % interval | unit | identified | |", "|---|---|---|---|---|---|"]
    for k, e in idf["estimates"].items():
        L.append(f"| {k} | {_fmt(e['value'])} | +-{_fmt(e['ci95'])} | {e['unit']} | "
                 f"{'yes' if e['identified'] else '**no**'} | {e['why_not'] or e['caution'] or e['doc']} |")
    dl = idf["declared_load"]
    if dl:
        L += ["", f"J_A = J_total - m r^2 with the declared load m = {dl['m_load']:g} kg, r = {dl['r_drum']:g} m; "
              f"the gravity torque implies m = {_fmt(dl['m_load_from_tau_gravity'])} kg."]
    L += ["", "Not identified by these records: " + (", ".join(idf["not_identified"]) or "none") + ".", "",
          "Fixed (not estimated; the prior's): " + ", ".join(f"{k} = {_fmt(v)}" for k, v in idf["fixed"].items()), "",
          "## Fit", ""]
    f = idf["fit"]
    worst = max(f["residual_over_noise"].values())
    if worst > MAX_FIT_RATIO:
        L += [f"**The fit does not explain the records: its residual is {worst:.1f}x their noise.** A local "
              "minimum (try other --segments, or a record that excites the friction knee) or dynamics the model "
              "lacks (a drive lag, friction of another shape); no estimate here is to be trusted.", ""]
    if not f["converged"]:
        L += ["**The last stage stopped at its evaluation budget, before any convergence criterion:** its parameters "
              "are not a minimum of the fit, and none is identified. Raise `--max-nfev`.", ""]
    for i, st in enumerate(f["stages"]):
        L.append(f"- stage {i + 1}: {st['segments']} segments, {st['evaluations']} evaluations, cost {st['cost']:.4g}, "
                 f"stopped by {st['stopped_by']}" + ("" if st["converged"] else " (a warning)"))
    L += [f"- output error over segments of {f['segments']} (per stage), cost {f['cost']:.4g}, {f['status']}",
          f"- residual rms: angle {f['residual_rms']['angle']:.3g} rad, p1 {f['residual_rms']['p1']:.3g} Pa, "
          f"p2 {f['residual_rms']['p2']:.3g} Pa (noise estimated at {f['noise']['angle']:.3g} rad, "
          f"{f['noise']['pressure']:.3g} Pa)",
          f"- condition of the normalised information matrix: {f['condition']:.3g}"]
    for w in f["weak_directions"]:
        L.append(f"- weakly seen direction (eigenvalue ratio {w['eigenvalue_ratio']:.2e}): {w['parameters']}")
    for pair, c in f["correlations_above_0.9"].items():
        L.append(f"- correlation {pair}: {c:.3f}")
    L += ["", "## Validation (records the fit did not use)", "",
          "| record | mode | fit angle | fit p1 | fit p2 | prior: angle | p1 | p2 |", "|---|---|---|---|---|---|---|---|"]
    for v in idf["validation"]:
        a, b = v["nrmse_percent"]["identified"], v["nrmse_percent"]["prior"]
        L.append(f"| {v['record']} | {v['mode']} | {a['angle']:.1f} % | {a['p1']:.1f} % | {a['p2']:.1f} % | "
                 f"{b['angle']:.1f} % | {b['p1']:.1f} % | {b['p2']:.1f} % |")
        L.append("")
        L.append(f"![validation {v['record']}](plots/validation_{v['record']}.png)")
        L.append("")
    L += ["", "## The parameter set", "", "```yaml", yaml.safe_dump({"params": params}, sort_keys=False).rstrip(),
          "```", ""]
    return "\n".join(L)


# ----------------------------------------------------------------------------- command
def build_parser() -> argparse.ArgumentParser:
    """The command line of ``./ehs identify`` (the Monte-Carlo study, ehs_tools.ident_study, parses its
    ``identify:`` options with it too: every plant of the study is fitted by this command line)."""
    ap = argparse.ArgumentParser(prog="ehs identify", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="bags to fit (ehs runs with the command, angle and pressures)")
    ap.add_argument("--out", required=True, help="the parameter set to write (config/plants/NAME.yaml)")
    ap.add_argument("--validate", nargs="*", default=[], help="bags NOT used in the fit, to validate on")
    ap.add_argument("--model", default="eha", choices=("eha", "valve"),
                    help="the plant model: the pump-controlled EHA (2.9)-(2.14) or the valve system (2.1)-(2.6)")
    ap.add_argument("--prior", default="",
                    help="parameter set for the fixed geometry (EHA: D_A, V01, V02 and the valves; valve: D_m, V_t) "
                         "and the friction shape (default: eha_bench_derived; valve: table_3_1)")
    ap.add_argument("--report", default="", help="report folder (default: runs/identify_NAME)")
    ap.add_argument("--fix", default="", help="comma-separated parameters to keep at the equation error's "
                                              "estimate (EHA: " + ", ".join(ident.EHA_PARAMS) + "; valve: "
                                              + ", ".join(ident.VALVE_PARAMS) + ")")
    ap.add_argument("--skip", type=float, default=1.0, help="seconds at the start of each bag to leave out")
    ap.add_argument("--segments", default="10,50,100", help="output-error segment lengths per stage [samples]")
    ap.add_argument("--substeps", type=int, default=0, help="RK4 steps per sample in the simulation (default: the "
                                                            "model's, 8 for the EHA, 20 for the valve system)")
    ap.add_argument("--max-nfev", type=int, default=100, help="output-error evaluations per stage: a budget; a stage "
                    "ends on --ftol, --xtol or --gtol, and a last stage that runs out of it identifies nothing")
    ap.add_argument("--ftol", type=float, default=ident.FTOL, help="output error: stop when a step lowers the cost by "
                    "less than this share of it (default %(default)g: ~0.05 units of chi^2 on the shipped experiments)")
    ap.add_argument("--xtol", type=float, default=ident.XTOL, help="output error: stop when the step is below this "
                    "share of the parameters (default %(default)g)")
    ap.add_argument("--workers", type=int, default=0, help="processes for the output error's simulations (default 0: "
                    "one per core, at most 8; 1: in this process)")
    ap.add_argument("--gtol", type=float, default=ident.GTOL, help="output error: stop when the scaled gradient is "
                    "below this (default %(default)g)")
    ap.add_argument("--load-mass", type=float, default=None, help="the load hanging on the drum [kg] (default: "
                                                                  "what the bag declares, else 0)")
    ap.add_argument("--drum-radius", type=float, default=None, help="the drum's radius [m]")
    ap.add_argument("--load-sign", type=float, default=None, choices=(1.0, -1.0))
    ap.add_argument("--motor-lag", action="store_true", help="eha: estimate the drive's first-order lag motor_tc "
                    "too (the pump speed a 5th state); without it the drive is a dead zone without dynamics")
    ap.add_argument("--mechanics-start", action="store_true", help="eha: start the output error from the mechanics "
                    "fitted alone on the measured pressures, tau1 profiled on a grid (ident.mechanics_start; measured "
                    "mixed on the Monte-Carlo study: docs/identification.md)")
    ap.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    return ap


def check_options(a) -> None:
    """The numeric options' ranges: an IdentifyError naming the option."""
    if not 0 <= a.workers <= 64:
        raise IdentifyError(f"--workers {a.workers}: want 0 (one per core) to 64")
    for opt in ("ftol", "xtol", "gtol"):
        v = getattr(a, opt)
        if not (math.isfinite(v) and 0.0 < v < 1.0):
            raise IdentifyError(f"--{opt} {v}: want a tolerance in (0, 1)")
    if not 1 <= a.max_nfev <= 100000:
        raise IdentifyError(f"--max-nfev {a.max_nfev}: want 1 to 100000 evaluations per stage")
    if not (math.isfinite(a.skip) and 0.0 <= a.skip <= 3600.0):
        raise IdentifyError(f"--skip {a.skip}: want 0 to 3600 s")


def model_of(a) -> tuple:
    """(prior set's name, the model (ident.EHAFixed ...), the free parameters, the stages' segment lengths)
    from the options, or an IdentifyError / ConfigError naming the option."""
    if a.mechanics_start and a.model != "eha":
        raise IdentifyError("--mechanics-start: the eha model's option (its torque balance on the measured pressures)")
    prior_name = a.prior or {"eha": "eha_bench_derived", "valve": "table_3_1"}[a.model]
    prior = load_param_set(prior_name, a.model)
    if a.motor_lag and a.model not in ident.LAG_MODELS:
        raise IdentifyError(f"--motor-lag: the {a.model} model has no drive lag to estimate")
    fx = (ident.LAG_MODELS if a.motor_lag else ident.MODELS)[a.model](prior)
    fix = tuple(x for x in a.fix.split(",") if x)
    bad = [x for x in fix if x not in fx.params]
    if bad:
        raise IdentifyError(f"--fix: unknown parameter(s) {', '.join(bad)}; valid: {', '.join(fx.params)}")
    free = tuple(k for k in fx.params if k not in fix)
    try:
        stages = tuple(int(x) for x in a.segments.split(","))
    except ValueError:
        raise IdentifyError(f"--segments {a.segments!r}: comma-separated segment lengths in samples") from None
    if not stages or min(stages) < 2 or max(stages) > 100000:
        raise IdentifyError("--segments: lengths of 2 to 100000 samples")
    return prior_name, fx, free, stages


def fit(a, recs: list, fx, free: tuple, stages: tuple, log=None) -> ident.Result:
    """The output-error fit the options ask for (the command's and the study's one call)."""
    return ident.identify(recs, fx, free=free, stages=stages, substeps=a.substeps, max_nfev=a.max_nfev, log=log,
                          ftol=a.ftol, xtol=a.xtol, gtol=a.gtol, workers=a.workers or ident.default_workers(),
                          mechanics=a.mechanics_start)


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    try:
        check_options(a)
    except IdentifyError as e:
        print(f"ehs identify: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    if out.suffix != ".yaml":
        print("ehs identify: --out must be a .yaml file (config/plants/NAME.yaml)", file=sys.stderr)
        return 2
    if out.exists() and not a.force:
        print(f"ehs identify: {out} exists (a parameter set others may select): choose another name or --force",
              file=sys.stderr)
        return 2
    name = out.stem
    report = Path(a.report or f"runs/identify_{name}")
    log = (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        prior_name, fx, free, stages = model_of(a)
        recs, excluded = [], {}
        for b in a.bags:
            recs += records_from_bag(b, a.skip, 4 * max(stages), a.model, excluded)
        vrecs = []
        for b in a.validate:
            vrecs += records_from_bag(b, a.skip, 100, a.model)
        for path, x in excluded.items():
            if x["safe_state"] or x["invalid_or_missing"]:
                log(f"identify: {path}: left out {left_out(x)}")
    except (IdentifyError, ConfigError, ValueError, bagio.BagError) as e:
        # the input: the bags, the options, the prior - refused before any fit (exit 2)
        print(f"ehs identify: {e}", file=sys.stderr)
        return 2
    try:
        declared = next((r.meta["load"] for r in recs if r.meta.get("load")), None) or (0.0, 0.05, 1.0)
        load = (a.load_mass if a.load_mass is not None else declared[0],
                a.drum_radius if a.drum_radius is not None else declared[1],
                a.load_sign if a.load_sign is not None else declared[2])
        log(f"identify ({a.model}): {len(recs)} record(s), {sum(r.n for r in recs)} samples"
            + (f"; declared load {load[0]:g} kg on r = {load[1]:g} m" if a.model == "eha" else ""))
        t0 = time.perf_counter()
        res = fit(a, recs, fx, free, stages, log)
        log(f"identify: fitted in {time.perf_counter() - t0:.0f} s")
        judged = judge(res)
        vals = []
        for r in vrecs:
            v = validate(r, res.theta, prior_name, fx, load)
            v["rec"] = r
            vals.append(v)
            log(f"validation {r.name}: fit angle {v['nrmse']['identified']['angle']:.1f} %, p1 "
                f"{v['nrmse']['identified']['p1']:.1f} %, p2 {v['nrmse']['identified']['p2']:.1f} % "
                f"(prior set: {v['nrmse']['prior']['angle']:.1f} / {v['nrmse']['prior']['p1']:.1f} / "
                f"{v['nrmse']['prior']['p2']:.1f} %)")
        summary = write_outputs(out, report, name, res, prior_name, fx, load, recs, vals, judged, excluded)
    except (IdentifyError, ConfigError, ValueError, bagio.BagError) as e:
        print(f"ehs identify: {e}", file=sys.stderr)
        return 1
    if a.json:
        print(jsonio.dumps(summary, indent=1))
    else:
        for k, e in summary["identified"]["estimates"].items():
            print(f"{k:12s} {e['value']:12.5g} +- {e['ci95']:.3g} {e['unit']:12s} "
                  f"{'' if e['identified'] else 'NOT IDENTIFIED: ' + e['why_not']}")
        print(f"wrote {out} and {report}/report.md")
    idf = summary["identified"]
    if idf["core_not_identified"]:
        print(f"ehs identify: NOT IDENTIFIED: {', '.join(idf['core_not_identified'])} (the file says so; param_set: "
              f"{name} refuses it unless the section says accept_unidentified: true)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
