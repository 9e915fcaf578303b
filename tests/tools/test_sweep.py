"""./ehs sweep (issue 20; ehs_tools.sweep): studies over scenario fields."""
from __future__ import annotations

import csv
import math

import pytest
import yaml

from ehs_core.params import ConfigError
from ehs_tools import sweep


def _study(tmp_path, **over):
    st = {"name": "t", "cases": [{"label": "DESMO-BC", "scenario": "scenarios/ch4_slow_desmo_bc.yaml"},
                                 {"label": "SESO-BC", "scenario": "scenarios/ch4_slow_seso_bc.yaml"}],
          "mode": "monte_carlo", "samples": 4, "seed": 3, "duration": 0.4,
          "vary": {"plant.params.J": {"uniform": [-0.2, 0.2], "relative": True},
                   "controller.params.k1": {"values": [300.0, 450.0]}}}
    st.update(over)
    f = tmp_path / "study.yaml"
    f.write_text(yaml.safe_dump({"study": st}))
    return f


def test_points_are_drawn_per_index_and_applied_to_the_named_field(tmp_path):
    st = sweep.load_study(str(_study(tmp_path)))
    p1, p2 = sweep.points(st), sweep.points(st)
    assert p1 == p2 and len(p1) == 4
    tl = sweep.tasks(st)
    assert len(tl) == 8
    # relative: J = 0.2 (Table 3-1) x (1 + U(-0.2, 0.2)), the same draw for both cases
    js = [t["values"]["plant.params.J"] for t in tl]
    assert all(0.16 <= j <= 0.24 for j in js) and js[:4] == js[4:]
    assert {t["values"]["controller.params.k1"] for t in tl} <= {300.0, 450.0}
    doc = dict(tl[0]["doc"])
    sweep.set_field(doc, "plant.params.J", 0.123)
    assert doc["ehs_plant"]["ros__parameters"]["plant"]["params"]["J"] == 0.123


def test_a_grid_is_every_combination(tmp_path):
    f = _study(tmp_path, mode="grid", vary={"plant.params.J": {"values": [0.18, 0.22]},
                                            "controller.params.k1": {"values": [300.0, 400.0, 450.0]}})
    st = sweep.load_study(str(f))
    assert len(sweep.points(st)) == 6


@pytest.mark.parametrize("vary, why", [
    ({"plant.params.J": {"uniform": [0.1]}}, "two numbers"),
    ({"plant.params.J": {"uniform": [0, 1], "values": [1]}}, "exactly one"),
    ({"nonsense.x": {"values": [1]}}, "unknown section"),
    ({"plant.params.J": {"gauss": [0, 1]}}, "unknown key"),
])
def test_a_bad_study_is_refused_with_the_field_named(tmp_path, vary, why):
    with pytest.raises(ConfigError) as e:
        sweep.load_study(str(_study(tmp_path, vary=vary)))
    assert why in str(e.value)


def test_same_seed_same_results_in_one_process_or_a_pool(tmp_path):
    """The study's determinism: a point's result does not depend on who runs it."""
    st = sweep.load_study(str(_study(tmp_path)))
    tl = sweep.tasks(st)
    one, _ = sweep.execute(tl, 1)
    pool, where = sweep.execute(tl, 2)
    assert "2 CPython processes" in where
    key = ("case", "point", "M_e", "digest")
    assert [tuple(r[k] for k in key) for r in one] == [tuple(r[k] for k in key) for r in pool]
    assert all(math.isfinite(r["M_e"]) and not r["error"] for r in one)
    # different draws give different runs (the variation reaches the plant)
    assert len({r["digest"] for r in one if r["case"] == "DESMO-BC"}) > 1


def test_the_command_writes_a_table_and_a_report(tmp_path):
    f = _study(tmp_path, samples=3)
    assert sweep.main([str(f), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    assert len(rows) == 6 and {"plant.params.J", "M_e", "digest"} <= set(rows[0])
    md = (tmp_path / "out" / "report.md").read_text()
    assert "Sensitivity" in md and "plant.params.J" in md
    assert (tmp_path / "out" / "plots" / "M_e_histogram.png").stat().st_size > 5000
    assert sweep.main([str(tmp_path / "missing.yaml")]) == 2


@pytest.mark.parametrize("name", sorted(p.name for p in (__import__("pathlib").Path(__file__).resolve().parents[2]
                                                          / "config" / "studies").glob("*.yaml")
                                         if "\nident_study:" not in p.read_text()))      # ./ehs ident-study's
def test_every_shipped_study_validates(name):
    st = sweep.load_study(f"studies/{name}")
    tl = sweep.tasks(st)
    assert tl and len(tl) == len(st["cases"]) * len(sweep.points(st))


def test_pypy_workers_compute_every_metric_to_the_bit(tmp_path):
    """--interpreter pypy: the same rows as this process, every metric bit for bit (the sums are fsum:
    numpy's differed in the last bit between the two venvs)."""
    from ehs_tools import pypy
    if pypy.interpreter() is None:
        pytest.skip("no PyPy environment (EHS_PYPY): ./ehs setup makes one where pypy3 is installed")
    st = sweep.load_study(str(_study(tmp_path, samples=3)))
    tl = sweep.tasks(st)
    here, _ = sweep.execute(tl, 1, "cpython")
    there, where = sweep.execute(tl, 2, "pypy")
    assert "PyPy" in where
    key = ("case", "point", *sweep.METRICS, "digest")
    assert [tuple(r[k] for k in key) for r in here] == [tuple(r[k] for k in key) for r in there]
    assert all(r["u_tv"] > 0 and r["u_rms"] > 0 for r in here)


def test_a_task_that_fails_in_a_pypy_worker_is_reported_not_hung(tmp_path):
    from ehs_tools import pypy, workers
    if pypy.interpreter() is None:
        pytest.skip("no PyPy environment (EHS_PYPY): ./ehs setup makes one where pypy3 is installed")
    ex = workers.PyPyPool(1)
    try:
        assert ex.map(math.sqrt, [4.0, 9.0]) == [2.0, 3.0]
        with pytest.raises(RuntimeError, match="math domain error"):
            ex.map(math.sqrt, [4.0, -1.0])
    finally:
        ex.close()


def test_a_case_with_an_overlay_runs_the_overlaid_gains(tmp_path):
    """A study case's overlay: (e.g. TUNED gains) is applied to every point of that case only."""
    ov = tmp_path / "ov.yaml"
    ov.write_text(yaml.safe_dump({"ehs_controller": {"ros__parameters": {"controller": {"params": {"k1": 300.0}}}}}))
    f = _study(tmp_path, samples=2, cases=[{"label": "base", "scenario": "scenarios/ch4_slow_desmo_bc.yaml"},
                                           {"label": "over", "scenario": "scenarios/ch4_slow_desmo_bc.yaml",
                                            "overlay": str(ov)}], vary={"plant.params.J": {"uniform": [-0.2, 0.2],
                                                                                           "relative": True}})
    tl = sweep.tasks(sweep.load_study(str(f)))
    rows, _ = sweep.execute(tl, 1)
    assert [t["doc"]["ehs_controller"]["ros__parameters"]["controller"]["params"]["k1"] for t in tl] == \
        [450.0, 450.0, 300.0, 300.0]
    assert rows[0]["digest"] != rows[2]["digest"] and rows[0]["plant.params.J"] == rows[2]["plant.params.J"]
    ov.write_text(yaml.safe_dump({"ehs_controller": {"controller": {}}}))
    with pytest.raises(ConfigError, match=r"cases\[1\].overlay"):
        sweep.tasks(sweep.load_study(str(f)))


def test_a_grid_over_a_choice_reports_every_point(tmp_path):
    """A grid may vary a string field (output.dead_zone: none | fixed): the summary and the report
    take it (the rank correlation is NaN for it; the old code raised ValueError after all the runs
    and wrote nothing), and a grid's report lists every point with each case's M_e."""
    f = _study(tmp_path, mode="grid", duration=0.4,
               cases=[{"label": "PID", "scenario": "scenarios/ch6a_pid.yaml"}],
               vary={"output.dead_zone": {"values": ["none", "fixed"]}, "output.dead_band": {"values": [20.0]},
                     "plant.dead_band": {"values": [0.0, 20.0]}})
    out = tmp_path / "out"
    assert sweep.main([str(f), "--out", str(out), "--workers", "1"]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["output.dead_zone"] for r in rows] == ["none", "none", "fixed", "fixed"]
    md = (out / "report.md").read_text()
    table = md.split("## Every point")[1]
    assert "| 2 | 20 | fixed | 0 |" in table and len([ln for ln in table.splitlines() if ln.startswith("| ")]) == 5
    assert len({r["digest"] for r in rows}) == 4            # every point reached the plant or the compensation
    assert math.isnan(sweep.spearman(["none", "fixed", "none"], [1.0, 2.0, 3.0]))
