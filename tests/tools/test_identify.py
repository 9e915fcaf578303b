"""./ehs identify (issue 19; ehs_tools.ident, ehs_tools.identify; docs/identification.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_core.files import load_param_set
from ehs_core.models.eha import GRAVITY, EHAModel
from ehs_core.params import ConfigError

ident = pytest.importorskip("ehs_tools.ident")


def _truth_theta(params, dead_band=0.0):
    p = params
    return {"J": p.J_A + p.m_load * p.r_drum ** 2, "B": p.B, "A_f": p.A_f, "tau1": p.tau1, "tau2": p.tau2,
            "tau_g": p.load_sign * p.m_load * GRAVITY * p.r_drum, "D_P": p.D_P, "C_t": p.C_t, "beta_e": p.beta_e,
            "dead_band": dead_band}


def test_the_array_model_is_the_plant_model():
    """eha_rhs is EHAModel.derivatives (2.9)-(2.12) with the valves, state by state - relief and check
    valves acting included."""
    import dataclasses
    p = dataclasses.replace(load_param_set("eha_ident_truth", "eha"), m_load=1.0)
    model = EHAModel(p)
    fx = ident.EHAFixed(p)
    th = _truth_theta(p)
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = (rng.uniform(-0.5, 1.5), rng.uniform(-1, 1), rng.uniform(-1e6, 1.2e7), rng.uniform(-1e6, 1.2e7))
        w = rng.uniform(-300, 300)
        want = model.derivatives(0.0, x + (0.0,), w)[:4]
        got = ident.eha_rhs(tuple(np.array([v]) for v in x), np.array([w]), th, fx)
        for a, b in zip(got, want):
            assert float(a[0]) == pytest.approx(b, rel=1e-12, abs=1e-9)


def test_the_simulation_is_the_simulated_plant(tmp_path):
    """ident.simulate reproduces PlantSimulator (dead band, saturation, RK4 sub-steps) sample for sample,
    given the plant's own command sequence: the output error compares like with like."""
    from conftest import short_scenario
    from ehs_runtime.runners import run
    from ehs_runtime.scenario import load_scenario

    scn = load_scenario(short_scenario(tmp_path, 0.5, "ident_eha_prbs.yaml"))
    assert scn.plant.plant.dead_band > 0 and scn.plant.sensors.encoder.enabled
    log = run(scn)
    p = scn.plant.true.params
    x0 = [np.array([v]) for v in EHAModel(p).initial_state(scn.plant.plant.initial_angle, 4.5e6)[:4]]
    out, _ = ident.simulate(x0, np.array([log.u[:-1]]), scn.plant.run.dt, _truth_theta(p, 31.4),
                            ident.EHAFixed(scn.plant.true.params), scn.plant.plant.substeps)
    # the run's true angle (x1 = e + r): what the plant integrated
    truth_angle = np.array(log.e) + np.array(log.r)
    assert np.max(np.abs(out[0, 0] - truth_angle)) < 1e-9


def test_the_mechanics_model_is_the_plants_torque_balance():
    """ident.MechanicsFixed (the --mechanics-start model): driven by the pressure difference, its (phi',
    phi'') are EHAModel's (2.9) at those pressures, and the records it reads carry P1 - P2 as the input."""
    import dataclasses
    p = dataclasses.replace(load_param_set("eha_ident_truth", "eha"), m_load=3.0)
    model = EHAModel(p)
    fx = ident.MechanicsFixed(p)
    th = _truth_theta(p)
    rng = np.random.default_rng(2)
    for _ in range(50):
        phi, v, p1, p2 = rng.uniform(0, 1), rng.uniform(-1, 1), rng.uniform(0, 1e7), rng.uniform(0, 1e7)
        want = model.derivatives(0.0, (phi, v, p1, p2, 0.0), 0.0)[:2]
        got = fx.rhs((np.array([phi]), np.array([v])), np.array([p1 - p2]), th)
        assert float(got[0][0]) == pytest.approx(want[0]) and float(got[1][0]) == pytest.approx(want[1], rel=1e-12)
    rec = ident.Record("r", 1e-3, np.zeros(3), np.arange(3.0), np.array([5e6, 6e6, 7e6]), np.array([1e6, 1e6, 2e6]))
    m = ident.mechanics_records([rec])[0]
    assert list(m.u) == [4e6, 5e6, 5e6] and not m.p1.any() and list(m.angle) == [0.0, 1.0, 2.0]


def test_contiguous_stretches():
    assert ident.contiguous([0, 1, 2, 3, 7, 8, 9, 20], 3) == [(0, 4), (4, 7)]
    assert ident.contiguous([], 1) == []


def test_the_fit_figure():
    y = np.sin(np.linspace(0, 10, 500))
    assert ident.nrmse_fit(y, y) == pytest.approx(100.0)
    assert ident.nrmse_fit(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert ident.nrmse_fit(y, y + 0.1 * np.std(y)) == pytest.approx(90.0, abs=0.5)


def _records(tmp_path, name, duration, edit=None, tag=""):
    from conftest import short_scenario
    from ehs_runtime.runners import run
    from ehs_runtime.scenario import load_scenario
    scn = load_scenario(short_scenario(tmp_path, duration, name, edit=edit, tag=tag))
    log = run(scn)
    rec = ident.Record(name, scn.plant.run.dt, np.array(log.u), np.array(log.y), np.array(log.p1), np.array(log.p2))
    return rec.piece(1000, rec.n), scn


# The documented accuracy (docs/identification.md, "Measured here") with a stated margin (issue 31: these
# were 10-15 %, about 10x what the fit reaches).  The EHA fit of the full bags came within 2.3 % for every
# parameter; the short records here, each stage converged (ftol/xtol, issue 30: a budget of 100 evaluations,
# not reached), reach 0.5 % (J), 1.1 % (beta_e, the lag fit), 1.5 % (J, a lag model on a drive without one) -
# the fit is deterministic, the margin is for another BLAS or CPU.
TOL = {"J": 0.03, "B": 0.03, "A_f": 0.03, "C_t": 0.03, "beta_e": 0.03, "dead_band": 0.03}
# the valve fit: C_t came within 3.5 % (-3.1 % here), every other parameter within 1.1 % (0.2 % here)
VALVE_TOL = {"J": 0.02, "B": 0.02, "beta_e": 0.02, "C_t": 0.05, "k_t": 0.02, "tau_c": 0.02}


def test_identify_recovers_a_non_nominal_plant_through_quantisation_and_noise(tmp_path):
    """Issue 19's first Done-when on a short record: the test plant eha_ident_truth (-20 .. +20 % off the
    prior), a 10 % drive dead band, 20,000 counts/rev and 25 kPa transmitter noise; the fit starts from
    the equation error (it never sees the truth) and must land within 10 % (J, B, A_f) and 15 % (C_t,
    beta_e, dead band).  The equation error alone does not (J +60 % here): the output error is needed."""
    from ehs_tools.identify import judge
    rec, scn = _records(tmp_path, "ident_eha_multisine.yaml", 9.0)
    assert scn.plant.sensors.encoder.enabled and scn.plant.sensors.pressure.noise_std > 0
    prior = load_param_set("eha_bench_derived", "eha")
    res = ident.identify_eha([rec], prior, stages=(10, 50), max_nfev=100, budget=16000, workers=2)
    truth = _truth_theta(scn.plant.true.params, scn.plant.plant.dead_band)
    err = {k: abs(res.theta[k] / truth[k] - 1.0) for k in TOL}
    print("\nshort fit: " + ", ".join(f"{k} {100 * e:+.2f} %" for k, e in err.items()))
    assert all(err[k] <= TOL[k] for k in TOL), err
    # the starting point was not already there (the test can fail)
    ee = res.equation_error.theta
    assert abs(ee["J"] / truth["J"] - 1.0) > 0.2
    # and the prior is off by what the truth set says
    assert abs(prior.J_A / scn.plant.true.params.J_A - 1.0) > 0.15
    j = judge(res)
    assert all(j[k]["identified"] for k in TOL), j


def test_the_lag_model_is_the_plant_model_with_a_motor_lag(tmp_path):
    """--motor-lag: EHALagFixed's 5-state simulation (the pump speed lagging the dead-zoned command)
    reproduces PlantSimulator with motor_tc > 0 sample for sample."""
    from conftest import short_scenario
    from ehs_runtime.runners import run
    from ehs_runtime.scenario import load_scenario

    def lag(d):
        d["ehs_plant"]["ros__parameters"]["plant"]["params"]["motor_tc"] = 0.005
    scn = load_scenario(short_scenario(tmp_path, 0.5, "ident_eha_prbs.yaml", edit=lag))
    log = run(scn)
    p = scn.plant.true.params
    assert p.motor_tc == 0.005
    x0 = [np.array([v]) for v in EHAModel(p).initial_state(scn.plant.plant.initial_angle, 4.5e6)]
    assert len(x0) == 5
    th = dict(_truth_theta(p, 31.4), motor_tc=0.005)
    out, _ = ident.simulate(x0, np.array([log.u[:-1]]), scn.plant.run.dt, th, ident.EHALagFixed(p),
                            scn.plant.plant.substeps)
    assert np.max(np.abs(out[0, 0] - (np.array(log.e) + np.array(log.r)))) < 1e-9
    # and the lag matters: the no-lag model of the same run is off by far more
    out0, _ = ident.simulate(x0[:4], np.array([log.u[:-1]]), scn.plant.run.dt, _truth_theta(p, 31.4),
                             ident.EHAFixed(load_param_set("eha_ident_truth", "eha")), scn.plant.plant.substeps)
    assert np.max(np.abs(out0[0, 0] - (np.array(log.e) + np.array(log.r)))) > 1e-6


def _lag(tc):
    def edit(d):
        d["ehs_plant"]["ros__parameters"]["plant"]["params"]["motor_tc"] = tc
    return edit


def test_identify_with_motor_lag_recovers_the_drives_lag(tmp_path):
    """The issue's "the motor's lag" (--motor-lag): the test plant with a 5-ms drive lag (corner 32 Hz,
    inside the multisine's 1-60 Hz), a 9-s multisine and 12 s of the slow ramps: the lag within 3 % (0.4 %
    here; the full bags gave +0.2 %), the other parameters within TOL, every one judged identified."""
    from ehs_tools.identify import judge
    ms, scn = _records(tmp_path, "ident_eha_multisine.yaml", 9.0, edit=_lag(0.005), tag="lag")
    rp, _ = _records(tmp_path, "ident_eha_ramps.yaml", 12.0, edit=_lag(0.005), tag="lagr")
    prior = load_param_set("eha_bench_derived", "eha")
    res = ident.identify([ms, rp], ident.EHALagFixed(prior), stages=(10, 50), max_nfev=100, budget=16000, workers=2)
    truth = dict(_truth_theta(scn.plant.true.params, scn.plant.plant.dead_band), motor_tc=0.005)
    tol = dict(TOL, motor_tc=0.03)
    err = {k: abs(res.theta[k] / truth[k] - 1.0) for k in tol}
    print("\nlag fit: " + ", ".join(f"{k} {100 * e:+.2f} %" for k, e in err.items()))
    assert all(err[k] <= tol[k] for k in tol), err
    j = judge(res)
    assert all(j[k]["identified"] for k in tol), {k: j[k]["why_not"] for k in tol}


def test_motor_lag_on_a_drive_without_lag_says_so_and_still_identifies_the_rest(tmp_path):
    """--motor-lag on records of a drive without dynamics: the lag is reported as not identified (no
    number to trust), and the other parameters come out as without --motor-lag.  (Started from the
    equation error's 1 ms - a sample's timing, not a lag - the fit traded the lag for a bulk modulus
    x3.5 and stalled; a lag the equation error does not see beyond a sample is now not fitted.)"""
    from ehs_tools.identify import judge
    ms, scn = _records(tmp_path, "ident_eha_multisine.yaml", 9.0, tag="nolag")
    rp, _ = _records(tmp_path, "ident_eha_ramps.yaml", 12.0, tag="nolagr")
    res = ident.identify([ms, rp], ident.EHALagFixed(load_param_set("eha_bench_derived", "eha")), stages=(10, 50),
                         max_nfev=100, budget=16000, workers=2)
    truth = _truth_theta(scn.plant.true.params, scn.plant.plant.dead_band)
    err = {k: abs(res.theta[k] / truth[k] - 1.0) for k in TOL}
    print(f"\nno-lag drive, lag model: motor_tc {res.theta['motor_tc']:.3g} s; "
          + ", ".join(f"{k} {100 * e:+.2f} %" for k, e in err.items()))
    assert all(err[k] <= TOL[k] for k in TOL), err
    j = judge(res)
    assert not j["motor_tc"]["identified"], j["motor_tc"]
    assert all(j[k]["identified"] for k in TOL), {k: j[k]["why_not"] for k in TOL}
    # and it is the fit without --motor-lag, number for number (a short one)
    kw = dict(stages=(10,), max_nfev=4, budget=3000)
    a = ident.identify([ms], ident.EHAFixed(load_param_set("eha_bench_derived", "eha")), **kw)
    b = ident.identify([ms], ident.EHALagFixed(load_param_set("eha_bench_derived", "eha")), **kw)
    assert b.theta["motor_tc"] == 0.0 and {k: b.theta[k] for k in a.theta} == a.theta


def test_the_lag_is_seen_where_there_is_one_and_not_where_there_is_none(tmp_path):
    """The lag's excitation figure (the share of the continuity's residual a lag explains): a record of
    the lagged plant shows it, the same record of the plant without lag does not - --motor-lag on a
    drive without dynamics reports the lag as not identified instead of a number."""
    prior = load_param_set("eha_bench_derived", "eha")
    with_lag, _ = _records(tmp_path, "ident_eha_multisine.yaml", 6.0, edit=_lag(0.005), tag="l5")
    without, _ = _records(tmp_path, "ident_eha_multisine.yaml", 6.0, tag="l0")
    ee1 = ident.equation_error([with_lag], ident.EHALagFixed(prior), 31)
    ee0 = ident.equation_error([without], ident.EHALagFixed(prior), 31)
    assert ee1.theta["motor_tc"] == pytest.approx(0.005, rel=0.3) and ee1.excitation["motor_tc"] > 1.0
    print(f"\nlag excitation: 5-ms plant {ee1.excitation['motor_tc']:.2f} (tau {ee1.theta['motor_tc']:.4g} s), "
          f"no lag {ee0.excitation['motor_tc']:.2f} (tau {ee0.theta['motor_tc']:.4g} s)")
    assert ee0.excitation["motor_tc"] < 0.3, (ee0.theta["motor_tc"], ee0.excitation["motor_tc"])


def test_identify_says_what_a_record_without_excitation_cannot_tell(tmp_path):
    """A record of the actuator held still (a set point, no excitation) carries no information on the
    inertia or the friction: the report must say so, not print a number for each as if it were known."""
    from ehs_tools.identify import judge

    def still(d):
        c = d["ehs_controller"]["ros__parameters"]
        c.pop("excitation", None)
        c["trajectory"] = {"type": "constant", "offset": 35.0}
    rec, _ = _records(tmp_path, "ident_eha_multisine.yaml", 5.0, edit=still, tag="still")
    assert np.ptp(rec.angle) < 0.01             # it barely moved
    res = ident.identify_eha([rec], load_param_set("eha_bench_derived", "eha"), stages=(10,), max_nfev=10,
                             budget=8000)
    j = judge(res)
    for k in ("J", "B", "A_f", "tau1", "dead_band"):
        assert not j[k]["identified"] and "excite" in j[k]["why_not"], (k, j[k])


def test_slow_ramps_alone_identify_the_friction_but_not_the_inertia(tmp_path):
    """The experiments have roles (docs/identification.md): ramps at constant speed see the friction
    curve and the load, not the inertia (the acceleration is zero on each leg)."""
    rec, _ = _records(tmp_path, "ident_eha_ramps.yaml", 12.0)
    ee = ident.equation_error([rec], ident.EHAFixed(load_param_set("eha_bench_derived", "eha")), 31)
    assert ee.excitation["J"] < 0.3 and ee.excitation["B"] > 1.0 and ee.excitation["tau_g"] > 1.0, ee.excitation


def test_esmobc_with_the_identified_set_tracks_as_with_the_true_model():
    """Issue 19's second Done-when, on the committed set config/plants/eha_identified.yaml (written by
    ./ehs identify from the identification bags; its provenance is in the file): ESMOBC on Ch. 6 a) with
    the plant eha_ident_truth, the identified nominal model within 10 % of the true one's M_e - and the
    prior set, which the identification started from, not (so the check can fail)."""
    from ehs_core.files import find_config, load_yaml
    from ehs_runtime.batch import run_one
    doc = load_yaml(find_config("plants/eha_identified.yaml"))
    assert doc["identified"]["bags"] and all(len(b["sha256"]) == 64 for b in doc["identified"]["bags"])
    me = {n: run_one(f"scenarios/ident_ch6a_esmobc_{n}.yaml")["M_e_deg"] for n in ("truemodel", "identified", "prior")}
    print(f"\nM_e: {me}")
    # docs/identification.md: +0.7 % on case a) (-1.6 % at most over the three cases); issue 19 asked 10 %
    assert abs(me["identified"] / me["truemodel"] - 1.0) <= 0.02, me
    assert me["prior"] / me["truemodel"] - 1.0 > 0.2, me


@pytest.mark.ros
def test_identify_from_bags_writes_a_selectable_set_with_provenance_and_a_report(tmp_path):
    """The command as a user runs it: an experiment's bags in, a parameter set (selectable by
    param_set, the bags' sha256 in it, a validation figure) and a report out; bad input refused."""
    import json
    import subprocess
    import sys

    import yaml

    from ehs_tools.identify import bag_sha256

    def cli(*args, timeout=600):
        p = subprocess.run([sys.executable, "-m", "ehs_tools.cli", *map(str, args)], capture_output=True, text=True,
                           timeout=timeout)
        return p.returncode, p.stdout, p.stderr
    exp = tmp_path / "exp.yaml"
    exp.write_text(yaml.safe_dump({"experiment": {"name": "id", "duration": 4.0, "runs": [
        {"label": "ms", "scenario": "scenarios/ident_eha_multisine.yaml"},
        {"label": "chirp", "scenario": "scenarios/ident_eha_chirp.yaml"}]}}))
    code, _, err = cli("experiment", exp, "--out", tmp_path / "runs")
    assert code == 0, err[-3000:]
    bags = tmp_path / "runs" / "bags"
    out = tmp_path / "plants" / "eha_test_id.yaml"
    code, stdout, err = cli("identify", bags / "ms", "--validate", bags / "chirp", "--out", out, "--report",
                            tmp_path / "rep", "--segments", "10", "--max-nfev", "6", "--json")
    # six evaluations on 4 s of data: the file is written, and says it is NOT IDENTIFIED (exit 1); param_set
    # refuses it unless the section accepts it (issue 30: it was headed IDENTIFIED and loaded like any set)
    assert code == 1 and "NOT IDENTIFIED" in err, err[-3000:]
    summary = json.loads(stdout)
    text = out.read_text()
    assert text.startswith("# eha_test_id: NOT IDENTIFIED") and "IDENTIFIED by" not in text.splitlines()[0], text[:300]
    doc = yaml.safe_load(text)
    assert doc["identified"]["verdict"] == "NOT IDENTIFIED" and doc["identified"]["core_not_identified"]
    import os
    os.environ["EHS_CONFIG_DIR"] = str(tmp_path)
    try:
        from ehs_core.files import load_param_set
        with pytest.raises(ConfigError, match="NOT IDENTIFIED"):
            load_param_set("eha_test_id", "eha")
        load_param_set("eha_test_id", "eha", accept_unidentified=True)
    finally:
        del os.environ["EHS_CONFIG_DIR"]
    assert doc["model"] == "eha" and set(doc["params"]) >= {"J_A", "B", "A_f", "D_P", "C_t", "beta_e"}
    idf = doc["identified"]
    assert idf["bags"][0]["sha256"] == bag_sha256(bags / "ms")
    assert idf["declared_load"]["m_load"] == 1.0
    assert idf["validation"][0]["record"] == "chirp" and "closed-loop" in idf["validation"][0]["mode"]
    assert math.isfinite(idf["validation"][0]["nrmse_percent"]["identified"]["angle"])
    assert summary["params"] == doc["params"]
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Validation" in md and (tmp_path / "rep" / "plots" / "validation_chirp.png").stat().st_size > 10_000
    # the set loads as a parameter set of the model (what param_set: does)
    from ehs_core.models.eha import EHAParams
    from ehs_core.params import from_mapping
    from_mapping(EHAParams, doc["params"], "params")
    # bad input: a clear message, exit 2 (issue 30: it was 1, a failed fit's code), nothing written
    code, _, err = cli("identify", bags / "ms", "--out", tmp_path / "x.yaml", "--fix", "J,nonsense")
    assert code == 2 and "nonsense" in err and not (tmp_path / "x.yaml").exists()
    code, _, err = cli("identify", tmp_path / "nobag", "--out", tmp_path / "y.yaml")
    assert code == 2 and "no such bag" in err
    before = out.read_text()
    code, _, err = cli("identify", bags / "ms", "--out", out)
    assert code == 2 and "--force" in err and out.read_text() == before


def test_the_valve_array_model_is_the_plant_model():
    """ValveFixed.rhs in (phi, phi', P_L) is ValveModel.derivatives (2.6) in (x1, x2, x3 = D_m P_L / J)."""
    from ehs_core.models.valve import ValveModel
    p = load_param_set("valve_ident_truth", "valve")
    model, fx = ValveModel(p), ident.ValveFixed(p)
    th = {"J": p.J, "B": p.B, "tau_c": p.tau_c, "tau_s": p.tau_s, "beta_e": p.beta_e, "C_t": p.C_t, "k_t": p.k_t,
          "P_s": p.P_s, "dead_band": 0.0}
    rng = np.random.default_rng(2)
    for _ in range(50):
        phi, v, PL, u = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-9e6, 9e6), rng.uniform(-10, 10)
        d = model.derivatives(0.0, (phi, v, p.D_m * PL / p.J), u)
        got = fx.rhs((np.array([phi]), np.array([v]), np.array([PL])), np.array([u]), th)
        assert float(got[0][0]) == pytest.approx(d[0]) and float(got[1][0]) == pytest.approx(d[1], rel=1e-9)
        assert float(got[2][0]) == pytest.approx(d[2] * p.J / p.D_m, rel=1e-9, abs=1e-3)


def test_identify_recovers_the_valve_system(tmp_path):
    """--model valve: the test plant valve_ident_truth (Table 5-1 moved off) from a multisine and a slow
    ramps record, through quantisation and noise; and no dead band is claimed where there is none."""
    from ehs_tools.identify import judge
    ms, scn = _records(tmp_path, "ident_valve_multisine.yaml", 20.0)
    rp, _ = _records(tmp_path, "ident_valve_ramps.yaml", 60.0)       # the friction knee needs the slow legs
    prior = load_param_set("table_5_1", "valve")
    res = ident.identify([ms, rp], ident.ValveFixed(prior), stages=(10, 50), max_nfev=100, budget=16000, workers=2)
    p = scn.plant.true.params
    print("\nvalve fit: " + ", ".join(f"{k} {100 * (res.theta[k] / getattr(p, k) - 1):+.2f} %"
                                     for k in VALVE_TOL))
    for k, tol in VALVE_TOL.items():
        assert res.theta[k] == pytest.approx(getattr(p, k), rel=tol), (k, res.theta[k], getattr(p, k))
        assert abs(getattr(prior, k) / getattr(p, k) - 1.0) > 0.05 or k == "k_t"
    j = judge(res)
    assert not j["dead_band"]["identified"] and j["J"]["identified"]


def test_a_stage_stops_on_a_stated_criterion_and_a_budget_that_runs_out_identifies_nothing(tmp_path):
    """Issue 30: every output-error stage stopped at its evaluation budget (the tolerances were 1e-10), and
    what it left was reported as identified.  Now a stage ends on ftol, xtol or gtol (ident.FTOL...), says
    which, and a last stage that runs out of budget is a warning whose parameters are not identified."""
    from ehs_tools.identify import judge, verdict
    rec, _ = _records(tmp_path, "ident_eha_multisine.yaml", 5.0)
    prior = load_param_set("eha_bench_derived", "eha")
    short = ident.identify_eha([rec], prior, stages=(10,), max_nfev=2, budget=4000)
    st = short.stages[-1]
    assert st.stop == 0 and not st.converged and st.stopped_by.startswith("budget"), (st.stop, st.status)
    j = judge(short)
    assert all("evaluation budget" in j[k]["why_not"] for k in j), j
    assert verdict("eha", j)[0] == "NOT IDENTIFIED"
    full = ident.identify_eha([rec], prior, stages=(10,), max_nfev=200, budget=4000)
    st = full.stages[-1]
    assert st.converged and st.stopped_by.split(":")[0] in ("ftol", "xtol", "gtol", "ftol and xtol"), \
        (st.stop, st.nfev, st.status)
    assert st.nfev < 200 and st.tolerances == {"ftol": ident.FTOL, "xtol": ident.XTOL, "gtol": ident.GTOL,
                                               "max_nfev": 200}
    assert not any("evaluation budget" in x["why_not"] for x in judge(full).values())
    # a converged fit that leaves twice the noise on a channel is a local minimum (the shipped experiments'
    # converged to one with beta_e +37 %, 2.2x on the angle): not identified; at 3.0x (before) it passed
    import dataclasses

    from ehs_tools.identify import MAX_FIT_RATIO, fit_ratio
    assert max(fit_ratio(full).values()) < MAX_FIT_RATIO
    worse = dataclasses.replace(full, stages=full.stages[:-1] + [dataclasses.replace(
        st, rms={k: v * 2.2 / max(fit_ratio(full).values()) for k, v in st.rms.items()})])
    assert 2.0 < max(fit_ratio(worse).values()) < 3.0
    assert all("the noise on the" in x["why_not"] for x in judge(worse).values())


def test_the_jacobians_simulations_in_worker_processes_give_the_same_fit(tmp_path):
    """--workers: the Jacobian's independent simulations go to spawned processes; the fit is the same
    number for number (measured: the 9-s multisine fit 32.0 s in one process, 18.0 s in two)."""
    rec, _ = _records(tmp_path, "ident_eha_multisine.yaml", 4.0)
    prior = load_param_set("eha_bench_derived", "eha")
    kw = dict(stages=(10,), max_nfev=4, budget=2000)
    one = ident.identify_eha([rec], prior, workers=1, **kw)
    two = ident.identify_eha([rec], prior, workers=2, **kw)
    assert one.theta == two.theta and one.stages[-1].cost == two.stages[-1].cost
    assert ident.default_workers() >= 1
