"""The offline batch (ehs_runtime.batch): metrics and digests of run_offline, a clear error for a bad
scenario, and PyPy computing bit for bit what CPython computes (the accelerator of issue 7's
offline figure).  Speed itself is measured by ``./ehs bench``, not here."""
import json
import os
import subprocess
import sys

import pytest

from ehs_runtime.batch import digest, run_batch, run_one
from ehs_core.files import find_config
from ehs_runtime.scenario import load_scenario, shortened
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_runtime.runners import run_offline

from ehs_tools import pypy

SHORT = ("scenarios/ch4_slow_deso_bc.yaml", "scenarios/ch5_slow_esobc.yaml", "scenarios/ch6a_esmobc.yaml")


def test_run_one_is_run_offline_with_its_metrics():
    row = run_one("scenarios/ch4_slow_seso_bc.yaml", duration=1.0)
    scn = shortened(load_scenario(str(find_config("scenarios/ch4_slow_seso_bc.yaml"))), 1.0)
    log = run_offline(scn)
    m = tracking_metrics(log.t, log.e, 0.5, 1.0)
    assert row["samples"] == len(log.t) == 1001
    assert row["digest"] == digest(log)
    assert row["M_e_deg"] == m.M_e * RAD2DEG
    assert row["steps_per_s"] > 0


def test_digest_tells_runs_apart():
    a = run_one("scenarios/ch4_slow_seso_bc.yaml", duration=0.3)["digest"]
    b = run_one("scenarios/ch4_slow_deso_bc.yaml", duration=0.3)["digest"]
    assert a != b


def test_batch_totals():
    res = run_batch(["scenarios/ch4_slow_seso_bc.yaml"], duration=0.2, repeat=2)
    assert [r["samples"] for r in res["runs"]] == [201, 201]
    assert res["samples"] == 402
    assert res["runs"][0]["digest"] == res["runs"][1]["digest"]      # deterministic


def test_bad_scenario_is_a_clear_error():
    r = subprocess.run([sys.executable, "-m", "ehs_runtime.batch", "scenarios/no_such.yaml"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "no_such.yaml" in r.stderr and "not found" in r.stderr


def test_strict_json_has_no_nan():
    from ehs_core import jsonio
    text = jsonio.dumps({"m": float("nan"), "runs": [(1.0, float("inf"))], "ok": 2.5})
    assert text == '{"m": null, "runs": [[1.0, null]], "ok": 2.5}'


def _need_pypy():
    if pypy.interpreter() is None:
        if os.environ.get("EHS_PYPY") == "none":
            pytest.skip("EHS_PYPY=none: the PyPy accelerator is switched off")
        pytest.fail("no PyPy environment: ./ehs setup makes one where pypy3 + pypy3-venv are installed "
                    "(sudo apt install pypy3 pypy3-venv), or set EHS_PYPY=none to go without")


def test_pypy_computes_what_cpython_computes():
    _need_pypy()
    out = pypy.run_batch([*SHORT, "--duration", "0.5"], timeout=600)
    assert out["interpreter"].startswith("PyPy")
    here = run_batch(list(SHORT), duration=0.5)
    assert [r["scenario"] for r in out["runs"]] == [r["scenario"] for r in here["runs"]]
    for a, b in zip(out["runs"], here["runs"]):
        assert a["samples"] == b["samples"] == 501
        assert a["digest"] == b["digest"], a["scenario"]          # bit-identical u and e columns
        assert a["M_e_deg"] == b["M_e_deg"]


def test_pypy_batch_reports_a_bad_scenario():
    _need_pypy()
    with pytest.raises(RuntimeError, match="not found"):
        pypy.run_batch(["scenarios/no_such.yaml"], timeout=120)


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "ehs_tools.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def _strict(text):
    def no_nan(s):
        raise AssertionError(f"non-JSON constant {s}")
    return json.loads(text, parse_constant=no_nan)


def test_convergence_cli_runs_and_writes_strict_json():
    """./ehs convergence as a user runs it (session 3 broke it with a lost import; nothing ran it)."""
    r = _cli("convergence", "scenarios/ch4_slow_deso_bc.yaml", "--substeps", "1", "2", "--duration", "0.5", "--json")
    assert r.returncode == 0, r.stderr
    rows = _strict(r.stdout)
    assert [x["substeps"] for x in rows] == [1, 2] and all(x["finite"] for x in rows)
    assert rows[0]["dM_e_vs_half_step"] < 0.05 and rows[0]["M_e"] > 0.0


def test_reproduce_and_convergence_under_pypy_print_what_cpython_prints():
    _need_pypy()
    for args in (("reproduce", "ch4", "--json"),
                 ("convergence", "scenarios/ch4_slow_deso_bc.yaml", "--substeps", "1", "2", "--duration", "2",
                  "--json")):
        cp, pp = _cli(*args), _cli(*args, "--pypy")
        assert cp.returncode == 0 and pp.returncode == 0, (cp.stderr, pp.stderr)
        assert pp.stdout == cp.stdout and _strict(cp.stdout)
