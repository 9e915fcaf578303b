"""./ehs reproduce: machine-readable output, and the continuous semantics of controllers with states."""
import copy
import json
import subprocess
import sys

import pytest

from conftest import ROOT, load_doc, write_doc
from ehs_runtime.scenario import load_scenario
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_runtime.runners import run


def test_reproduce_ch4_json_is_strict_and_keyed(tmp_path):
    out = subprocess.run([sys.executable, "-m", "ehs_tools.reproduce", "ch4", "--json"], capture_output=True,
                         text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)                       # strict JSON: no NaN
    cell = d["tables"]["Table 4-2 (slow, deg)"]["DESMO-BC"]["M_e"]
    assert cell["thesis"] == 0.0864
    assert abs(cell["rel_diff"]) < 0.15              # issue 3: DESMO-BC within 15 % of Table 4-2
    t42 = d["tables"]["Table 4-2 (slow, deg)"]
    assert t42["DESMO-BC"]["M_e"]["project"] < t42["DESO-BC"]["M_e"]["project"] < t42["SESO-BC"]["M_e"]["project"]
    for w in ("450", "400", "350"):
        assert abs(d["tables"]["Fig. 4-2 open-loop ESMO (max estimation errors)"][f"omega = {w}"]
                   ["d1 [rad/s^2]"]["rel_diff"]) < 0.05


def test_unknown_chapter_is_a_clear_error():
    out = subprocess.run([sys.executable, "-m", "ehs_tools.reproduce", "ch9"], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert out.returncode == 2 and "invalid choice" in out.stderr and "ch4" in out.stderr


def test_pid_continuous_and_sampled_agree(tmp_path):
    doc = copy.deepcopy(load_doc("ch5_slow_pid.yaml"))
    doc["/**"]["ros__parameters"]["run"].update(duration=6.0, window_t0=4.0, window_t1=6.0)
    s = load_scenario(write_doc(doc, tmp_path / "pid.yaml"))
    mc = tracking_metrics(*(lambda lg: (lg.t, lg.e))(run(s, "continuous")), 4.0, 6.0).scaled(RAD2DEG)
    ms = tracking_metrics(*(lambda lg: (lg.t, lg.e))(run(s, "sampled")), 4.0, 6.0).scaled(RAD2DEG)
    assert mc.M_e == pytest.approx(ms.M_e, rel=0.02)
    assert mc.M_e > 0.1                                # PID cannot reject (5.49): a large error remains
