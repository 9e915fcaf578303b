"""./ehs tune (issue 20; ehs_tools.tune): gain tuning with Optuna over a Monte-Carlo set of plants."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import optuna
import pytest
import yaml

from ehs_core.files import find_config, load_yaml
from ehs_core.params import ConfigError
from ehs_runtime.scenario import with_overlays
from ehs_tools import sweep, tune


def _study(tmp_path, name="study.yaml", cases=None, vary=None, **tune_over):
    t = {"trials": 7, "seed": 3, "startup": 3, "prune_every": 1,
         "params": {"controller.params.k1": {"low": 100.0, "high": 1000.0, "log": True},
                    "observer.params.omega1": {"low": 100.0, "high": 1000.0, "log": True}},
         "objectives": [{"metric": "M_e", "over": "max"}],
         "constraints": [{"metric": "saturated_pct", "over": "max", "le": 5.0}]}
    t.update(tune_over)
    st = {"name": "t", "cases": cases or [{"label": "DESO-BC", "scenario": "scenarios/ch4_slow_deso_bc.yaml"}],
          "mode": "monte_carlo", "samples": 2, "seed": 5, "duration": 0.6,
          "vary": vary if vary is not None else {"plant.params.J": {"uniform": [-0.2, 0.2], "relative": True}},
          "tune": t}
    f = tmp_path / name
    f.write_text(yaml.safe_dump({"study": st}, sort_keys=False))
    return f


@pytest.mark.parametrize("change, why", [
    ({"cases": [{"label": "a", "scenario": "scenarios/ch4_slow_deso_bc.yaml"},
                {"label": "b", "scenario": "scenarios/ch4_slow_seso_bc.yaml"}]}, "exactly one case"),
    ({"params": {"plant.params.B": {"low": 1.0, "high": 2.0}}}, "the controller's"),
    ({"params": {"controller.params.k1": {"low": 5.0, "high": 1.0}}}, "low < high"),
    ({"params": {"controller.params.k1": {"low": 0.0, "high": 1.0, "log": True}}}, "low > 0"),
    ({"objectives": [{"metric": "speed", "over": "max"}]}, "unknown metric"),
    ({"objectives": [{"metric": "M_e", "over": "worst"}]}, "valid: max"),
    ({"constraints": [{"metric": "u_tv", "over": "max"}]}, "the limit"),
    ({"sampler": "cmaes"}, "valid: tpe"),
    ({"budget": 3}, "unknown key"),
])
def test_bad_tuning_studies_are_refused_with_the_key_named(tmp_path, change, why):
    cases = change.pop("cases", None)
    f = _study(tmp_path, cases=cases, **change)
    with pytest.raises(ConfigError) as e:
        tune.load_tune(str(f))
    assert why in str(e.value)


def test_a_tuned_field_cannot_also_be_drawn_and_the_baseline_must_lie_in_the_range(tmp_path):
    f = _study(tmp_path, vary={"controller.params.k1": {"uniform": [-0.1, 0.1], "relative": True}})
    with pytest.raises(ConfigError, match="either drawn or tuned"):
        tune.load_tune(str(f))
    # the scenario's k1 is 450: a range that excludes it cannot hold the baseline trial
    f = _study(tmp_path, params={"controller.params.k1": {"low": 500.0, "high": 900.0}})
    assert tune.main([str(f), "--out", str(tmp_path / "o"), "--workers", "1"]) == 2


def _trials(path):
    return [{k: r[k] for k in r if k not in ("seconds",)} for r in csv.DictReader(open(path))]


def test_a_resumed_study_is_the_uninterrupted_one_pruning_is_sound_and_the_overlay_reproduces(tmp_path, capsys):
    f = _study(tmp_path)
    assert tune.main([str(f), "--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    assert tune.main([str(f), "--out", str(tmp_path / "b"), "--workers", "1", "--trials", "3"]) == 0
    assert len(_trials(tmp_path / "b" / "trials.csv")) == 3
    assert tune.main([str(f), "--out", str(tmp_path / "b"), "--workers", "1"]) == 0       # resumed to 7
    a, b = _trials(tmp_path / "a" / "trials.csv"), _trials(tmp_path / "b" / "trials.csv")
    assert len(a) == 7 and a == b

    st = tune.load_tune(str(f))
    study = optuna.load_study(study_name="t", storage=f"sqlite:///{tmp_path / 'a' / 'study.db'}")
    trials = study.get_trials()
    # trial 0 is the scenario's own gains
    assert trials[0].user_attrs["baseline"] and trials[0].params == {"controller.params.k1": 450.0,
                                                                     "observer.params.omega1": 450.0}
    # a trial is pruned only when its worst so far already exceeds the best finished trial's worst
    pruned = [fr for fr in trials if fr.state.name == "PRUNED"]
    assert pruned, "the test's study should prune (prune_every 1, 3 plants)"
    for fr in pruned:
        earlier = [e.values[0] for e in trials[:fr.number] if e.state.name == "COMPLETE" and tune._feasible(e)]
        assert max(r["M_e"] for r in fr.user_attrs["runs"]) > min(earlier)
        assert len(fr.user_attrs["runs"]) < 3
    for fr in trials:
        if fr.state.name == "COMPLETE":
            assert len(fr.user_attrs["runs"]) == 3 and fr.values[0] == max(r["M_e"] for r in fr.user_attrs["runs"])
    # the chosen trial is the best feasible one and its overlay, applied to the scenario, reproduces its run
    chosen = tune.best_trial(study, st["tune"])
    done = [fr for fr in trials if fr.state.name == "COMPLETE" and tune._feasible(fr)]
    assert chosen.values[0] == min(fr.values[0] for fr in done)
    ov = (tmp_path / "a" / "overlay.yaml")
    assert ov.read_text().startswith("# TUNED gains - NOT the thesis's")
    doc = with_overlays(load_yaml(find_config("scenarios/ch4_slow_deso_bc.yaml")), [yaml.safe_load(ov.read_text())])
    r = sweep.run_point({"doc": doc, "values": {}, "duration": 0.6, "row": {"case": "x", "point": "nominal"}})
    nominal = tune.nominal_metrics(chosen)
    assert r["digest"] == nominal["digest"] and r["M_e"] == nominal["M_e"]
    assert "TUNED gains are not the thesis's" in (tmp_path / "a" / "report.md").read_text()


def test_a_study_changed_under_its_storage_is_refused_until_fresh(tmp_path, capsys):
    f = _study(tmp_path, trials=2)
    assert tune.main([str(f), "--out", str(tmp_path / "s"), "--workers", "1"]) == 0
    f = _study(tmp_path, trials=2, seed=4)
    assert tune.main([str(f), "--out", str(tmp_path / "s"), "--workers", "1"]) == 2
    assert "another specification" in capsys.readouterr().err
    assert tune.main([str(f), "--out", str(tmp_path / "s"), "--workers", "1", "--fresh"]) == 0


def test_multi_objective_study_writes_a_pareto_front(tmp_path):
    f = _study(tmp_path, trials=6, sampler="nsga2",
               objectives=[{"metric": "M_e", "over": "max"}, {"metric": "u_tv", "over": "mean"}])
    assert tune.main([str(f), "--out", str(tmp_path / "m"), "--workers", "1", "--json"]) == 0
    md = (tmp_path / "m" / "report.md").read_text()
    assert "## Pareto front" in md and "mean(u_tv)" in md
    study = optuna.load_study(study_name="t", storage=f"sqlite:///{tmp_path / 'm' / 'study.db'}")
    front = tune.pareto([fr for fr in study.get_trials() if fr.state.name == "COMPLETE" and tune._feasible(fr)])
    for a in front:           # no member of the front is dominated by another trial
        for b in study.get_trials():
            if b.state.name == "COMPLETE" and tune._feasible(b) and b.values != a.values:
                assert not all(x <= y for x, y in zip(b.values, a.values))


def test_tune_and_sweep_do_not_load_ray_or_optuna_into_the_nodes():
    """The dependency is optional for the rest: the demo, the nodes and the loop import neither."""
    code = ("import sys, ehs_runtime.runners, ehs_runtime.batch, ehs_tools.sweep, ehs_tools.workers, "
            "ehs_controllers.controller_node, ehs_plant_sim.plant_node, ehs_tools.demo; "
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('ray', 'optuna'))))")
    r = subprocess.run([sys.executable, "-c", "import json; " + code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout) == []


_STUDIES = __import__("pathlib").Path(__file__).resolve().parents[2] / "config" / "studies"


@pytest.mark.parametrize("name", sorted(p.name for p in _STUDIES.glob("*.yaml") if "tune:" in p.read_text()))
def test_every_shipped_tuning_study_validates_and_holds_the_thesis_gains(name):
    st = tune.load_tune(f"studies/{name}")
    p = tune.Problem(st)
    assert len(p.draws) == 1 + st["samples"]
    for s in st["tune"]["params"]:
        assert s.contains(p.base_gains[s.path]), s.path
    assert math.isfinite(sum(p.base_gains.values()))


def test_the_shipped_overlays_are_labelled_tuned_and_load_on_their_scenarios():
    """Every overlay in config/overlays says TUNED and loads on the scenario it names."""
    from ehs_runtime.scenario import scenario_from_doc
    d = _STUDIES.parent / "overlays"
    files = sorted(d.glob("*.yaml"))
    assert files
    for f in files:
        text = f.read_text()
        assert text.startswith("# TUNED gains - NOT the thesis's"), f.name
        scen = text.split("An overlay of ", 1)[1].split(":", 1)[0].strip()
        doc = with_overlays(load_yaml(find_config(f"scenarios/{scen}")), [yaml.safe_load(text)])
        scn = scenario_from_doc(doc, f.name)
        assert scn.controller.run.name.endswith("_tuned")


def test_the_shipped_plant_overlays_change_only_the_plant_and_say_so():
    """config/overlays/plant holds variants of the simulated plant (e.g. a drive's top speed): labelled
    NOT in the thesis, no controller or observer section (gains are TUNED overlays, above), and each
    loads on the scenario it names and changes its plant."""
    from ehs_runtime.scenario import scenario_from_doc
    files = sorted((_STUDIES.parent / "overlays" / "plant").glob("*.yaml"))
    assert files
    for f in files:
        text = f.read_text()
        assert text.startswith("# NOT in the thesis - a PLANT variant"), f.name
        over = yaml.safe_load(text)
        assert set(over) == {"ehs_plant"}, f.name
        scen = text.split("An overlay of ", 1)[1].split(":", 1)[0].strip()
        base = load_yaml(find_config(f"scenarios/{scen}"))
        scn = scenario_from_doc(with_overlays(base, [over]), f.name)
        assert scn.plant.plant != scenario_from_doc(base, scen).plant.plant, f.name


@pytest.mark.ros
def test_the_tuned_overlay_reproduces_its_number_through_ehs_experiment(tmp_path):
    """The overlay ./ehs tune writes, applied by an experiment's run (``overlay:``) over the ROS graph in
    lockstep, gives the tuning study's nominal-plant M_e (and the offline run's commands)."""
    f = _study(tmp_path, trials=3)
    assert tune.main([str(f), "--out", str(tmp_path / "t"), "--workers", "1", "--overlay",
                      str(tmp_path / "tuned.yaml")]) == 0
    study = optuna.load_study(study_name="t", storage=f"sqlite:///{tmp_path / 't' / 'study.db'}")
    chosen = tune.best_trial(study, tune.load_tune(str(f))["tune"])
    assert not chosen.user_attrs.get("baseline"), "the test wants a tuned trial that is not the baseline"
    exp = tmp_path / "exp.yaml"
    exp.write_text(yaml.safe_dump({"experiment": {
        "name": "tuned", "duration": 0.6, "windows": [[0.3, 0.6]],
        "runs": [{"label": "thesis", "scenario": "scenarios/ch4_slow_deso_bc.yaml"},
                 {"label": "TUNED", "scenario": "scenarios/ch4_slow_deso_bc.yaml", "overlay": str(tmp_path / "tuned.yaml")}]}}))
    r = subprocess.run([sys.executable, "-m", "ehs_tools.cli", "experiment", str(exp), "--out", str(tmp_path / "e"),
                        "--json"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    runs = {x["label"]: x for x in res["runs"]}
    base = next(fr for fr in study.get_trials() if fr.user_attrs.get("baseline"))
    assert runs["TUNED"]["windows"][0]["M_e"] == pytest.approx(tune.nominal_metrics(chosen)["M_e"], rel=1e-9)
    assert runs["thesis"]["windows"][0]["M_e"] == pytest.approx(tune.nominal_metrics(base)["M_e"], rel=1e-9)
    assert all(v["identical"] for v in res["lockstep_vs_offline"].values())


def test_a_bad_overlay_in_an_experiment_is_refused_with_the_run_named(tmp_path):
    from ehs_tools.experiment import load_experiment
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"ehs_controller": {"controller": {"params": {"k1": 1.0}}}}))
    exp = tmp_path / "exp.yaml"
    exp.write_text(yaml.safe_dump({"experiment": {"runs": [
        {"label": "x", "scenario": "scenarios/ch4_slow_deso_bc.yaml", "overlay": str(bad)}]}}))
    with pytest.raises(ConfigError) as e:
        load_experiment(str(exp))
    assert "runs[0].overlay" in str(e.value) and "ros__parameters" in str(e.value)
    # an overlay's bad value is refused as the scenario's would be
    bad.write_text(yaml.safe_dump({"ehs_controller": {"ros__parameters": {"controller": {"params": {"k1": "high"}}}}}))
    with pytest.raises(ConfigError, match="k1"):
        load_experiment(str(exp))


def test_a_tuning_case_overlay_reaches_the_trials(tmp_path):
    """The case's overlay: is in the document every trial runs, as in the draws' (it was read for the
    draws only)."""
    ov = tmp_path / "ov.yaml"
    ov.write_text(yaml.safe_dump({"ehs_controller": {"ros__parameters": {"controller": {"params": {"k3": 123.0}}}}}))
    f = _study(tmp_path, cases=[{"label": "DESO-BC", "scenario": "scenarios/ch4_slow_deso_bc.yaml",
                                 "overlay": str(ov)}])
    p = tune.Problem(tune.load_tune(str(f)))
    assert p.doc["ehs_controller"]["ros__parameters"]["controller"]["params"]["k3"] == 123.0
    assert all(t["doc"] is p.doc for t in p.tasks({}, 0, 3))
