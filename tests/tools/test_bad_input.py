"""Issue 31: the bad inputs a user reaches by a typo, as the issue found them, refused by the command with
exit 2, the field named and no traceback - before anything runs (each took minutes, ran until killed,
or crashed with OverflowError / TypeError before)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

STUDY = """\
study:
  name: bad
  cases:
    - {label: DESMO-BC, scenario: scenarios/ch4_slow_desmo_bc.yaml}
  mode: monte_carlo
  samples: SAMPLES
  seed: 1
  duration: DURATION
  vary:
    plant.params.J: VARY
"""


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "ehs_tools.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def _refused(r, field):
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    assert "Traceback" not in out, out
    assert field in out, out


@pytest.mark.parametrize("samples, duration, vary, field", [
    ("-1", "0.4", "{uniform: [-0.2, 0.2], relative: true}", "study.samples"),        # exited 0, M_e NaN
    ("1e12", "0.4", "{uniform: [-0.2, 0.2], relative: true}", "study.samples"),      # YAML 1.1: a string
    ("1.0e+12", "0.4", "{uniform: [-0.2, 0.2], relative: true}", "study.samples"),   # ran until killed
    ("2", "0.4", "{uniform: [-1.0e+308, 1.0e+308]}", "vary.plant.params.J.uniform"),  # OverflowError
    ("2", "0.4", "{values: [.nan, .inf]}", "vary.plant.params.J.values[0]"),         # TypeError
    ("2", "0.4", "{uniform: [0.3, 0.1]}", "vary.plant.params.J.uniform"),
    ("2", "0.4", "{normal: [0.2, -1.0]}", "vary.plant.params.J.normal"),
    ("2", "0.4", "{uniform: [-0.2, 0.2], relative: 'yes'}", "vary.plant.params.J.relative"),
    ("2", "1.0e+308", "{uniform: [-0.2, 0.2], relative: true}", "study.duration"),
    ("2", "-1.0", "{uniform: [-0.2, 0.2], relative: true}", "study.duration"),
])
@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_a_bad_study_exits_2_naming_the_field(tmp_path, samples, duration, vary, field, command):
    text = STUDY.replace("SAMPLES", samples).replace("DURATION", duration).replace("VARY", vary)
    if command == "tune":
        text += "  tune: {trials: 2, params: {controller.params.k1: {low: 100.0, high: 500.0}}}\n"
    f = tmp_path / "study.yaml"
    f.write_text(text)
    _refused(_cli(command, str(f), "--out", str(tmp_path / "out")), field)


@pytest.mark.parametrize("tune, field", [
    ("{trials: 1.0e+12, params: {controller.params.k1: {low: 100.0, high: 500.0}}}", "study.tune.trials"),
    ("{trials: 2, params: {controller.params.k1: {low: .nan, high: 500.0}}}", "tune.params.controller.params.k1"),
    ("{trials: 2, params: {controller.params.k1: {low: -1.0e+308, high: 1.0e+308}}}",
     "tune.params.controller.params.k1"),
    ("{trials: 2, params: {controller.params.k1: {choices: [.inf]}}}", "tune.params.controller.params.k1.choices[0]"),
])
def test_a_bad_tuning_section_exits_2_naming_the_field(tmp_path, tune, field):
    text = STUDY.replace("SAMPLES", "2").replace("DURATION", "0.4").replace(
        "VARY", "{uniform: [-0.2, 0.2], relative: true}") + f"  tune: {tune}\n"
    f = tmp_path / "study.yaml"
    f.write_text(text)
    _refused(_cli("tune", str(f), "--out", str(tmp_path / "out")), field)


@pytest.mark.parametrize("run, field", [
    ("{duration: 1.0e+308}", "run.duration"),                    # OverflowError in ./ehs experiment
    ("{duration: 100000.0}", "run.duration"),                    # past a day: the stated bound
])
def test_a_scenario_with_an_unbounded_run_is_refused_by_the_experiment(tmp_path, run, field):
    from ehs_core.files import find_config
    base = find_config("scenarios/ch4_slow_desmo_bc.yaml")
    scn = tmp_path / "scn.yaml"
    import yaml
    doc = yaml.safe_load(base.read_text())
    doc["/**"]["ros__parameters"]["run"].update(yaml.safe_load(run))
    scn.write_text(yaml.safe_dump(doc))
    exp = tmp_path / "exp.yaml"
    exp.write_text(f"experiment:\n  name: bad\n  runs:\n    - {{label: A, scenario: {scn}}}\n")
    _refused(_cli("experiment", str(exp), "--out", str(tmp_path / "out")), field)
