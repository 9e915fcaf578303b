"""./ehs identify (issue 19; ehs_tools.ident, ehs_tools.identify; docs/identification.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_core.files import load_param_set
from ehs_core.models.eha import GRAVITY, EHAModel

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
    fx = ident.Fixed(p)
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
                            ident.Fixed(scn.plant.true.params), scn.plant.plant.substeps)
    # the run's true angle (x1 = e + r): what the plant integrated
    truth_angle = np.array(log.e) + np.array(log.r)
    assert np.max(np.abs(out[0, 0] - truth_angle)) < 1e-9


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


TOL = {"J": 0.10, "B": 0.10, "A_f": 0.10, "C_t": 0.15, "beta_e": 0.15, "dead_band": 0.15}


def test_identify_recovers_a_non_nominal_plant_through_quantisation_and_noise(tmp_path):
    """Issue 19's first Done-when on a short record: the test plant eha_ident_truth (-20 .. +20 % off the
    prior), a 10 % drive dead band, 20,000 counts/rev and 25 kPa transmitter noise; the fit starts from
    the equation error (it never sees the truth) and must land within 10 % (J, B, A_f) and 15 % (C_t,
    beta_e, dead band).  The equation error alone does not (J +60 % here): the output error is needed."""
    from ehs_tools.identify import judge
    rec, scn = _records(tmp_path, "ident_eha_multisine.yaml", 9.0)
    assert scn.plant.sensors.encoder.enabled and scn.plant.sensors.pressure.noise_std > 0
    prior = load_param_set("eha_bench_derived", "eha")
    res = ident.identify_eha([rec], prior, stages=(10, 50), max_nfev=20, budget=16000)
    truth = _truth_theta(scn.plant.true.params, scn.plant.plant.dead_band)
    err = {k: abs(res.theta[k] / truth[k] - 1.0) for k in TOL}
    assert all(err[k] <= TOL[k] for k in TOL), err
    # the starting point was not already there (the test can fail)
    ee = res.equation_error.theta
    assert abs(ee["J"] / truth["J"] - 1.0) > 0.2
    # and the prior is off by what the truth set says
    assert abs(prior.J_A / scn.plant.true.params.J_A - 1.0) > 0.15
    j = judge(res)
    assert all(j[k]["identified"] for k in TOL), j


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
    ee = ident.equation_error([rec], ident.Fixed(load_param_set("eha_bench_derived", "eha")), 31)
    assert ee.excitation["J"] < 0.3 and ee.excitation["B"] > 1.0 and ee.excitation["tau_g"] > 1.0, ee.excitation
