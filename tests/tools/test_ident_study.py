"""./ehs ident-study: the Monte-Carlo acceptance study of ./ehs identify (issue 30; ehs_tools.ident_study;
docs/identification.md, "Acceptance study")."""
from __future__ import annotations

import math

import pytest

from ehs_core.files import load_param_set
from ehs_core.params import ConfigError

S = pytest.importorskip("ehs_tools.ident_study")
SHIPPED = "studies/ident_eha_montecarlo.yaml"


def _study(tmp_path, **edit):
    import yaml
    from ehs_core.files import find_config
    doc = yaml.safe_load(find_config(SHIPPED).read_text())
    doc["ident_study"].update(edit)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(doc))
    return str(p)


def test_the_shipped_study_draws_its_plants_within_the_stated_ranges():
    """Issue 30's plants: 12, every fitted parameter within +-35 % of the base set, a lag of 0-30 ms, a dead
    band of 0-15 % of full speed, 0-20 kg on the drum; seeded (the same plants every run), and spread over
    those ranges (not all near the base)."""
    st = S.load_study(SHIPPED)
    p = st["params"]
    assert (p.plants, p.spread, p.lag_max, p.dead_band_max, p.load_max) == (12, 0.35, 0.03, 0.15, 20.0)
    base = load_param_set(p.base, "eha")
    plants = S.draw_plants(p)
    assert len(plants) == 12 and plants == S.draw_plants(p)
    for pl in plants:
        for k in S.DRAWN:
            assert abs(pl["params"][k] / getattr(base, k) - 1.0) <= 0.35 + 1e-12, (k, pl)
        assert pl["params"]["tau1"] >= pl["params"]["tau2"]
        assert 0.0 <= pl["params"]["motor_tc"] <= 0.03 and 0.0 <= pl["m_load"] <= 20.0
        assert 0.0 <= pl["dead_band"] <= 0.15 * base.omega_max
    rel = [pl["params"]["J_A"] / base.J_A - 1.0 for pl in plants]
    assert max(rel) > 0.15 and min(rel) < -0.15          # far off the base both ways, not a +-20 % cloud
    assert max(pl["params"]["motor_tc"] for pl in plants) > 0.02
    other = S.draw_plants(type(p)(**{**{f: getattr(p, f) for f in p.__dataclass_fields__}, "seed": p.seed + 1}))
    assert other != plants


def test_a_drawn_plant_is_the_simulated_plant():
    """plant_doc puts the drawn plant into the experiment's scenario: the simulator's true parameters,
    dead band and load are the draw's; for the ESMOBC cases (whole=False) the case's own load stays and
    the drive has no dead band."""
    from ehs_runtime.scenario import scenario_from_doc
    st = S.load_study(SHIPPED)
    pl = S.draw_plants(st["params"])[3]
    label, doc = st["fit"][0]
    scn = scenario_from_doc(S.plant_doc(doc, pl), label)
    tp = scn.plant.true.params
    for k in S.DRAWN + ("motor_tc",):
        assert getattr(tp, k) == pytest.approx(pl["params"][k], rel=1e-15), k
    assert tp.m_load == pl["m_load"] and scn.plant.plant.dead_band == pl["dead_band"]
    truth = S.truth_theta(pl)
    assert truth["J"] == pytest.approx(tp.J_A + tp.m_load * tp.r_drum ** 2)
    lab, edoc = st["esmobc"][1]                       # ch6b: 21 kg
    e = scenario_from_doc(S.plant_doc(edoc, pl, whole=False), lab)
    assert e.plant.true.params.m_load == 21.0 and e.plant.plant.dead_band == 0.0
    assert e.plant.true.params.J_A == pytest.approx(pl["params"]["J_A"], rel=1e-15)


def test_the_score_tells_a_hit_a_miss_and_a_wrong_estimate():
    """hit: identified and within tolerance; miss: the tool said not identified (its reason kept); wrong:
    it said identified and is out of tolerance.  A truth near zero is judged against the floor; the
    coverage counts an interval that holds the truth."""
    truth = {"J": 0.2, "B": 50.0, "dead_band": 0.3, "motor_tc": 0.0}
    judged = {"J": {"value": 0.21, "ci95": 0.02, "identified": True, "why_not": ""},
              "B": {"value": 60.0, "ci95": 1.0, "identified": True, "why_not": ""},
              "dead_band": {"value": 1.2, "ci95": 0.1, "identified": False, "why_not": "95 % interval +-20 %"},
              "motor_tc": {"value": 0.0008, "ci95": 0.001, "identified": True, "why_not": ""}}
    sc = S.score(truth, judged, {"J": 0.10, "B": 0.10, "dead_band": 0.15, "motor_tc": 0.15},
                 {"dead_band": 1.57, "motor_tc": 0.001})
    assert sc["J"]["verdict"] == "hit" and sc["J"]["covers"]
    assert sc["B"]["verdict"] == "wrong" and not sc["B"]["covers"]
    assert sc["dead_band"]["verdict"] == "miss" and sc["dead_band"]["why_not"] == "95 % interval +-20 %"
    assert sc["motor_tc"]["verdict"] == "hit" and math.isnan(sc["motor_tc"]["rel_error"])    # within the floor
    rows = [{"score": sc, "passed": False, "fit_seconds": 10.0, "esmobc": [{"ratio": 1.05}, {"ratio": 0.8}]}]
    summ = S.summarise(rows, 0.10)
    assert summ["per_parameter"]["B"] == {"hit": 0, "miss": 0, "wrong": 1, "covered": 0, "identified": 1}
    assert summ["coverage_95"] == pytest.approx(2 / 3)        # J and motor_tc of the three identified
    assert (summ["esmobc_within"], summ["esmobc_runs"], summ["esmobc_worst_ratio"]) == (1, 2, 0.8)


def test_the_samples_are_taken_as_identify_takes_a_bag():
    """After --skip, not answered in the safe state, with finite sensors, in stretches of min_len:
    what is left out is counted."""
    n = 3000
    run = {"plant": 0, "label": "prbs", "dt": 0.001, "k": list(range(n)), "u": [1.0] * n, "y": [0.1] * n,
           "p1": [4e6] * n, "p2": [4e6] * n, "safe": [False] * n}
    for i in range(2000, 2100):
        run["safe"][i] = True                     # the guard latched for 0.1 s
    run["p1"][2500] = math.nan
    exc = {}
    recs = S.records(run, 1.0, 400, exc)
    assert [r.n for r in recs] == [1000, 400, 499]
    assert exc["prbs"] == {"samples": n, "after_skip": 2000, "usable": 1899, "safe_state": 100,
                           "invalid_or_missing": 1}


@pytest.mark.parametrize("edit, key", [
    ({"plants": 0}, "ident_study.plants"),
    ({"spread": 1.5}, "ident_study.spread"),
    ({"bogus": 1}, "ident_study.bogus"),
    ({"identify": ["--ftol", "2"]}, "ident_study.identify"),
    ({"identify": ["--model", "valve"]}, "ident_study.identify"),
    ({"identify": ["--no-such-option"]}, "ident_study.identify"),
    ({"tolerances": {"D_A": 0.1}}, "ident_study.tolerances.D_A"),
    ({"floors": {"J": -1.0}}, "ident_study.floors.J"),
    ({"experiments": {"fit": ["scenarios/no_such.yaml"]}}, "ident_study.experiments.fit[0]"),
    ({"base": "no_such_set"}, "ident_study.base"),
])
def test_bad_study_files_are_refused_naming_the_key(tmp_path, edit, key, capsys):
    with pytest.raises(ConfigError) as e:
        S.load_study(_study(tmp_path, **edit))
    assert e.value.path == key
    assert S.main([_study(tmp_path, **edit), "--out", str(tmp_path / "o")]) == 2


def test_the_study_runs_end_to_end_on_one_short_plant(tmp_path):
    """The machinery, quickly (not the acceptance: 3-s experiments, a 5-evaluation budget): the plant's
    experiments run, it is fitted by ./ehs identify's own fit, scored, and the report names what was not
    identified - a budget-stopped fit is never a pass (exit 1)."""
    import json
    path = _study(tmp_path, plants=1, duration=3.0, esmobc=[],
                  identify=["--motor-lag", "--segments", "10,50", "--max-nfev", "5", "--workers", "1"])
    out = tmp_path / "out"
    rc = S.main([path, "--out", str(out), "--workers", "1", "--interpreter", "cpython"])
    d = json.loads((out / "study.json").read_text())
    row = d["plants"][0]
    assert rc == (0 if row["passed"] else 1)
    assert len(row["excluded"]) == 3 and all(v["usable"] >= 2000 for v in row["excluded"].values())
    assert set(row["score"]) == set(S.TOLERANCES) and len(row["stopped_by"]) == 2
    if row["stopped_by"][-1].startswith("budget"):          # never a pass, every parameter a miss, and why
        assert not row["passed"] and all(s["verdict"] == "miss" for s in row["score"].values())
        assert all("evaluation budget" in s["why_not"] for s in row["score"].values())
    md = (out / "report.md").read_text()
    assert f"{int(row['passed'])} of 1 plants passed" in md and "| plant | lag ms |" in md


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 30 is open: on the shipped study the fit reaches a wrong minimum on "
                                       "most plants (docs/identification.md, 'Acceptance study')")
def test_the_shipped_acceptance_study(tmp_path):
    """Issue 30's acceptance, with the one command: every plant identified within tolerance, ESMOBC
    within 10 % (about 40 minutes here)."""
    assert S.main([SHIPPED, "--out", str(tmp_path / "out")]) == 0
