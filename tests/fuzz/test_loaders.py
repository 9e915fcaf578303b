"""Property-based fuzzing of every loader that takes a user's file (issue 31; Hypothesis).

Each loader gets shipped, valid documents with 1-4 mutations (tests/fuzz/strategies.py) and documents
that are not mappings at all.  The property: the document loads - and what it loads stays within the
stated bounds (a run of at most a day, a study of at most 10,000 points) - or the loader refuses it with
a ConfigError naming the field.  Any other exception is a traceback a user would see (the commands turn
ConfigError into exit 2 with the message: tests/tools/test_bad_input.py runs them).

Bounded for CI: ``EHS_FUZZ_EXAMPLES`` examples per loader (200 by default); Hypothesis prints the
falsifying document and the seed to reproduce it (``--hypothesis-seed``) on a failure; no example
database is written into the checkout.
"""
from __future__ import annotations

import os

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ehs_core.files import find_config, load_yaml
from ehs_core.params import ConfigError

from .strategies import mutated, whole_nasty

EXAMPLES = int(os.environ.get("EHS_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
DAY = 86400.0


def _doc(name):
    return load_yaml(find_config(name))


def _refused_or_loaded(load, doc):
    """Run ``load(doc)``: a ConfigError with a field is a refusal; anything else but success fails."""
    try:
        return load(doc)
    except ConfigError as e:
        assert isinstance(e.path, str) and e.message, (e.path, e.message)
        assert "Traceback" not in str(e)
        return None


def _write(tmp_path_factory, doc, name="doc.yaml"):
    d = tmp_path_factory.mktemp("fuzz")
    f = d / name
    f.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    return f


# ------------------------------------------------------------------ scenarios and node parameters
SCENARIOS = ["scenarios/ch3_dob_bc.yaml", "scenarios/ch4_slow_desmo_bc.yaml", "scenarios/ch5_slow_nnsmc.yaml",
             "scenarios/ch6a_esmobc.yaml", "scenarios/ch7_case1_deso_ofrc.yaml", "scenarios/hw_emulated_ch6a_esmobc.yaml",
             "scenarios/bench_ch6a_esmobc.yaml"]
SCENARIO_DOCS = [_doc(n) for n in SCENARIOS]


def _scenario(doc):
    from ehs_runtime.scenario import scenario_from_doc
    scn = scenario_from_doc(doc, "<fuzz>")
    r = scn.plant.run
    assert 0.0 < r.duration <= DAY and 0 < r.n_samples <= int(DAY / r.dt) + 1, r
    return scn


@FUZZ
@given(st.sampled_from(SCENARIO_DOCS).flatmap(mutated))
def test_scenarios(case):
    doc, _done = case
    _refused_or_loaded(_scenario, doc)


@FUZZ
@given(whole_nasty())
def test_scenarios_that_are_not_mappings(doc):
    _refused_or_loaded(_scenario, doc)


def _bridge_and_loop(doc):
    """The sections rt_loop and the bridge read besides the plant's and the controller's: ehs_bridge
    (bridge_config) and ehs_rt (RtParams, as rt_loop binds it: '/**' run and model left out)."""
    from ehs_core.params import from_mapping
    from ehs_hw_bridge.bridge_config import bridge_config
    from ehs_runtime.rt import RtParams
    from ehs_runtime.scenario import node_parameters
    cfg = bridge_config(node_parameters(doc, "ehs_bridge", "<fuzz>"))
    assert cfg.run.duration <= DAY
    rt = from_mapping(RtParams, {k: v for k, v in node_parameters(doc, "ehs_rt", "<fuzz>").items()
                                 if k not in ("run", "model")}, "")
    assert rt.seconds <= DAY
    return cfg, rt


HW_DOCS = [_doc("scenarios/hw_emulated_rt_ch6a_esmobc.yaml"), _doc("scenarios/bench_ch6a_esmobc.yaml")]


@FUZZ
@given(st.sampled_from(HW_DOCS).flatmap(mutated))
def test_bridge_and_loop_sections(case):
    doc, _done = case
    _refused_or_loaded(_bridge_and_loop, doc)


# ------------------------------------------------------------------ commissioning (the bench file)
def _commission(doc):
    from ehs_hw_bridge.commission import bench_from_doc
    return bench_from_doc(doc, "<fuzz>")


@FUZZ
@given(st.sampled_from([_doc("scenarios/commission_emulated.yaml")]).flatmap(mutated))
def test_commissioning_files(case):
    doc, _done = case
    _refused_or_loaded(_commission, doc)


@FUZZ
@given(whole_nasty())
def test_commissioning_files_that_are_not_mappings(doc):
    _refused_or_loaded(_commission, doc)


# ------------------------------------------------------------------ overlays
OVERLAYS = ["overlays/ch6a_esmobc_tuned.yaml", "overlays/ch7_case1_deso_ofrc_tuned.yaml"]
OVERLAY_BASES = {"overlays/ch6a_esmobc_tuned.yaml": "scenarios/ch6a_esmobc.yaml",
                 "overlays/ch7_case1_deso_ofrc_tuned.yaml": "scenarios/ch7_case1_deso_ofrc.yaml"}


@FUZZ
@given(st.sampled_from(OVERLAYS).flatmap(lambda n: st.tuples(st.just(n), mutated(_doc(n)))))
def test_overlays(case):
    from ehs_runtime.scenario import with_overlays
    name, (ov, _done) = case
    base = _doc(OVERLAY_BASES[name])
    _refused_or_loaded(lambda o: _scenario(with_overlays(base, [o], ["<fuzz overlay>"])), ov)


# ------------------------------------------------------------------ experiments, studies, tuning (files)
@FUZZ
@given(st.sampled_from(["experiments/ch4_slow.yaml", "experiments/ch6a.yaml"]).map(_doc).flatmap(mutated))
def test_experiments(tmp_path_factory, case):
    from ehs_tools.experiment import load_experiment
    doc, _done = case
    f = _write(tmp_path_factory, doc)

    def load(_):
        ex, runs = load_experiment(str(f))
        assert 0 < len(runs) and ex.get("duration", 0.0) <= DAY
        return ex, runs
    _refused_or_loaded(load, doc)


def _study(f):
    from ehs_tools import sweep
    s = sweep.load_study(str(f))
    assert 1 <= s["samples"] <= sweep.MAX_POINTS and len(sweep.points(s)) <= sweep.MAX_POINTS
    assert s.get("duration") is None or 0.0 < s["duration"] <= DAY
    sweep.tasks(s)                       # the cases' scenarios and the relative variations' bases
    return s


@FUZZ
@given(st.sampled_from(["studies/ch4_robustness.yaml", "studies/ch6_deadzone.yaml"]).map(_doc).flatmap(mutated))
def test_studies(tmp_path_factory, case):
    doc, _done = case
    f = _write(tmp_path_factory, doc)
    _refused_or_loaded(lambda _: _study(f), doc)


@FUZZ
@given(st.sampled_from(["studies/ch6a_esmobc_tune.yaml", "studies/ch7_deso_ofrc_tune.yaml"]).map(_doc)
       .flatmap(mutated))
def test_tuning_studies(tmp_path_factory, case):
    from ehs_tools import sweep, tune
    doc, _done = case
    f = _write(tmp_path_factory, doc)

    def load(_):
        s = tune.load_tune(str(f))
        assert 1 <= s["tune"]["trials"] <= tune.MAX_TRIALS
        sweep.tasks(s)
        return s
    _refused_or_loaded(load, doc)


@pytest.mark.parametrize("loader", ["experiment", "study", "tune"])
@FUZZ
@given(doc=whole_nasty())
def test_files_that_are_not_mappings(tmp_path_factory, loader, doc):
    from ehs_tools import experiment, sweep, tune
    f = _write(tmp_path_factory, doc)
    load = {"experiment": experiment.load_experiment, "study": sweep.load_study, "tune": tune.load_tune}[loader]
    _refused_or_loaded(lambda _: load(str(f)), doc)
