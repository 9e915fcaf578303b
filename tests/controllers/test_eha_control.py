"""Ch. 6-7: the ESMO (6.2), the DSC controllers (6.16)-(6.19)/(7.26)-(7.42), super-twisting (6.26),
and the Ch. 6-7 scenarios on the EHA."""
import math

import pytest

from ehs_core.files import find_config
from ehs_runtime.scenario import load_scenario
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_core.models.eha import EHAModel
from ehs_core.files import load_param_set
from ehs_core.params import ConfigError
from ehs_core.signals import Estimate, Limits, Measurement, Reference
from ehs_runtime.runners import run
from ehs_controllers.dsc import DSC, DSCParams
from ehs_controllers.stw import STWParams, SuperTwisting
from ehs_observers.esmo import ESMO, ESMOParams
from conftest import LinearModel, run_linear

CH6 = [f"ch6{c}_{k}" for c in "abc" for k in ("esmobc", "pid", "pidvff", "stw")]
CH7 = [f"ch7_{c}_{k}" for c in ("case1", "case2") for k in ("deso_ofrc", "seso_ofrc", "vfpid")]


def test_esmo_recovers_velocity_and_a_constant_matched_disturbance_from_position_only():
    obs = ESMO(ESMOParams(omega=60.0, eta=0.5, eps=1e-3), None)
    obs.model = LinearModel()
    est, x = run_linear(obs, d1=0.0, d2=50.0, T=4.0)
    assert est.state("x2") == pytest.approx(x[1], abs=2e-3)
    assert est.d2 == pytest.approx(50.0, rel=0.02)
    # the sliding variable x1 - x1_hat sits inside its boundary layer
    assert abs(x[0] - est.state("x1")) < 3 * 1e-3
    v = dict(est.extras)
    assert abs(v["v_eq"]) < 0.5 and v["omega"] == 60.0


def test_invalid_gains_are_named():
    with pytest.raises(ConfigError, match="omega"):
        ESMOParams(omega=0.0)
    with pytest.raises(ConfigError, match="tau1"):
        DSCParams(tau1=0.0)
    with pytest.raises(ConfigError, match="l2"):
        STWParams(l2=-1.0)


def _eha():
    return EHAModel(load_param_set("eha_bench_derived", "eha"))


def test_dsc_uses_the_esmo_injection_as_619_prints():
    """On the first sample the filters start at alpha (7.27): a v_eq of delta shifts alpha1 by -delta, and
    the command by (-k3 (k2 + 3w) - 1 - 3 w^2) delta / g2 (6.19)."""
    model, p = _eha(), DSCParams(k1=80.0, k2=505.0, k3=30.0)
    ref = Reference(t=1.0, r=0.3, r_d=0.1, r_dd=0.0, r_ddd=0.0)
    m = Measurement(k=0, t=1.0, angle=0.31)
    w, delta = 120.0, 1e-3

    def cmd(v):
        c = DSC(p, model, Limits(-1e9, 1e9))
        est = Estimate("esmo", states=(0.31, 0.09, 100.0, 0.0), state_names=("x1", "x2", "x3", "xe"), d2=5.0,
                       extras=(("v_eq", v), ("omega", w)))
        return c.step(ref, m, est, 1e-3)
    c0, c1 = cmd(0.0), cmd(delta)
    g = model.g_in(0.31, 100.0, 0.0)
    expected = (-p.k3 * (p.k2 + 3 * w) - 1.0 - 3 * w * w) * delta / g
    assert c1.u_raw - c0.u_raw == pytest.approx(expected, rel=1e-9)
    v0 = dict(zip(c0.virtual_names, c0.virtual))
    assert v0["alpha1"] == pytest.approx(ref.r_d - p.k1 * (0.31 - 0.3))


def test_super_twisting_standard_form():
    c = SuperTwisting(STWParams(l1=400.0, l2=20.0), None, Limits(-300.0, 300.0))
    ref = Reference(t=0.0, r=0.0)
    c1 = c.step(ref, Measurement(0, 0.0, 0.04), Estimate("none"), 1e-3)
    assert c1.u == pytest.approx(-400.0 * 0.2)                  # u = -l1 |e|^0.5 sgn e + v, v(0) = 0
    c2 = c.step(ref, Measurement(1, 1e-3, -0.01), Estimate("none"), 1e-3)
    assert c2.u == pytest.approx(400.0 * 0.1 - 20.0 * 1e-3)      # v integrated -l2 sgn(e) over the first sample


def test_super_twisting_integrates_the_printed_law_with_the_stabilising_sign():
    c = SuperTwisting(STWParams(l1=400.0, l2=20.0, form="printed"), None, Limits(-300.0, 300.0))
    ref = Reference(t=0.0, r=0.0)
    dt = 1e-3
    c1 = c.step(ref, Measurement(0, 0.0, 0.01), Estimate("none"), dt)
    assert c1.u == 0.0                                    # u is a state: u(t_0) = 0
    c2 = c.step(ref, Measurement(1, dt, 0.01), Estimate("none"), dt)
    assert c2.u == pytest.approx(dt * (-400.0 * 0.1) - 0.5 * 20.0 * dt * dt)
    assert c.v == pytest.approx(-2 * 20.0 * dt)
    for k in range(2, 5000):                              # clamped at the limit (anti-windup)
        c.step(ref, Measurement(k, k * dt, 1.0), Estimate("none"), dt)
    assert c.u == -300.0 and c.v >= -300.0


@pytest.mark.parametrize("name", CH6 + CH7)
@pytest.mark.parametrize("sem", ["sampled", "continuous"])
def test_every_eha_scenario_runs_in_both_semantics(name, sem, tmp_path):
    from conftest import short_scenario
    f = short_scenario(tmp_path, duration=3.0, name=f"{name}.yaml")
    log = run(load_scenario(f), sem)
    assert all(math.isfinite(v) for v in log.e) and all(math.isfinite(u) for u in log.u)
    assert max(abs(u) for u in log.u) <= 314.0


def _me(name, sem="sampled"):
    s = load_scenario(find_config(f"scenarios/{name}.yaml"))
    log = run(s, sem)
    return tracking_metrics(log.t, log.e, *s.plant.run.window).scaled(RAD2DEG).M_e


@pytest.mark.parametrize("case", "abc")
def test_esmobc_has_the_smallest_error_of_the_four_ch6_controllers(case):
    me = {k: _me(f"ch6{case}_{k}") for k in ("esmobc", "pid", "pidvff", "stw")}
    assert me["esmobc"] < min(me["pid"], me["pidvff"], me["stw"]), me


def test_pilot_operated_check_valves_lock_the_load_when_the_pump_stops():
    """Remark 2-2: with the pump still, V1/V2 seal the chambers.  A 21 kg load then stays put
    (actuator leakage set to 0 here), while with the valves always open it sinks through the pump."""
    import dataclasses
    from ehs_core.integrators import rk4
    # Coulomb friction (45 N m) alone would hold 21 kg on a 5 cm drum: take it out to see the valves
    base = dataclasses.replace(load_param_set("eha_bench_derived", "eha"), m_load=21.0, C_At_frac=0.0, A_f=0.0)
    drift = {}
    for lock in (0.0, 1.0):
        m = EHAModel(dataclasses.replace(base, po_lock_speed=lock))
        x = m.initial_state(0.5, p_mean=3.0e6)
        for k in range(2000):                                      # 2 s, pump command 0
            x = rk4(lambda t, s: m.derivatives(t, s, 0.0), k * 1e-3, x, 1e-3, 8)
        drift[lock] = x[0] - 0.5
    assert drift[0.0] < -0.05                                      # sinks with the pump path open
    assert abs(drift[1.0]) < 2e-3                                  # held by V1/V2
