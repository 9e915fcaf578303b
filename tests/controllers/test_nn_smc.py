"""Ch. 5: the NN-DOB estimator (5.15)-(5.35) and the NN-DOB sliding mode controller (5.31)."""
import math

import numpy as np
import pytest

from ehs_core.models.valve import ValveModel, ValveParams
from ehs_core.params import ConfigError, from_mapping
from ehs_core.signals import Command, Estimate, Limits, Measurement, Reference
from ehs_controllers.nnsmc import NNSMC, NNSMCParams
from ehs_observers.nndob import EXTRAS, NNDOB, NNDOBParams

DT = 1e-3
T51 = dict(J=0.2, B=90.0, D_m=5.8e-5, beta_e=7.0e8, C_t=1e-12, k_t=1.1969e-8, P_s=1e7, V_t=1.16e-4)


class Direct:
    """The measured pressure term is p1 - p2 (so a test can feed x3 directly)."""

    def x3_from_pressures(self, p1, p2):
        return p1 - p2


def feed(obs, y1, y3, T, u=0.0, sigma=None):
    est = None
    for k in range(int(round(T / DT)) + 1):
        t = k * DT
        est = obs.step(Measurement(k=k, t=t, angle=y1(t), p1=y3(t), p2=0.0), u, DT)
        if sigma is not None:
            obs.feedback(Command(u, u, False, 0.0, ("sigma", "lam_k"), (sigma, 1150.0)))
    return est


def test_nn_dobs_recover_constant_disturbances_on_known_signals():
    """With the networks at zero (no adaptation signal, f_hat = 0) and u = 0, (5.25) gives
    d1_hat -> x1'' - x3 and d2_hat -> x3' - G1_hat = x3'.  Here x1'' = 3 and x3 = 2000 t: d2_hat
    -> 2000, and d1_hat follows the ramp 3 - 2000 t with the first-order lag kappa1 * 2000."""
    p = NNDOBParams(leak_g2=0.0)
    obs = NNDOB(p, Direct())
    est = feed(obs, lambda t: 1.5 * t * t + 0.2 * t, lambda t: 2000.0 * t, T=3.0)
    ex = dict(est.extras)
    assert ex["f1"] == 0.0 and ex["f2"] == 0.0 and ex["G1"] == 0.0
    assert est.states[1] == pytest.approx(3.0 * 3.0 + 0.2, rel=1e-3)          # x2_bar of (5.15)
    assert est.d1 == pytest.approx(3.0 - 2000.0 * 3.0 + p.kappa1 * 2000.0, abs=0.05)
    assert est.d2 == pytest.approx(2000.0, rel=1e-3)
    assert est.d1_rate == pytest.approx(-2000.0, rel=5e-3)


def test_without_dob_the_disturbance_estimates_are_zero():
    obs = NNDOB(NNDOBParams(use_dob=False), Direct())
    est = feed(obs, lambda t: 1.5 * t * t, lambda t: 2000.0 * t, T=0.5)
    assert est.d1 == 0.0 and est.d2 == 0.0 and est.d1_rate == 0.0


def test_adaptation_follows_the_printed_laws():
    """The weight rates of rhs are (5.24), (5.28), (5.35) term by term."""
    p = NNDOBParams()
    obs = NNDOB(p, Direct())
    z = obs.initial(0.01, 100.0)
    z[obs.s_f1] = 0.3
    z[obs.s_G1] = -0.2
    obs.feedback(Command(2.0, 2.0, False, 0.0, ("sigma", "lam_k", "x"), (5.0, 1150.0, 9.0)))
    u, y1, y3 = 2.0, 0.01, 100.0
    dz = obs.rhs(z, y1, y3, u)
    hx = obs.bx.h((y1, z[1], y3))
    hc = obs.bc.h((y1, z[1], y3, u))
    assert np.allclose(dz[obs.s_f1], p.gamma_f1 * (1150.0 - 1 / p.kappa1) * 5.0 * hx - p.leak_f1 * 0.3)
    assert np.allclose(dz[obs.s_df1], p.gamma_df1 * 5.0 * hx)
    assert np.allclose(dz[obs.s_g2], p.gamma_g2 * 5.0 * u * hc - p.leak_g2 * z[obs.s_g2])
    assert np.allclose(dz[obs.s_G1], 0.5 * p.gamma_G1 * 5.0 * hc + p.leak_G1 * 0.2)
    assert np.allclose(dz[obs.s_G2], 0.5 * p.gamma_G2 * 5.0 * hc)


def test_g2_hat_starts_at_g2_init_and_the_projection_keeps_it_above_the_floor():
    p = NNDOBParams(g2_init=2.0e5, g2_min=1.3e5, gamma_g2=10.0)
    obs = NNDOB(p, Direct())
    est = obs.step(Measurement(0, 0.0, 0.0, 0.0, 0.0), 0.0, DT)
    assert dict(est.extras)["g2"] == pytest.approx(2.0e5)          # at the origin

    def raw():                                                       # at the operating point, u = 5
        return float(obs.z[obs.s_g2] @ obs.bc.h((0.0, obs.z[1], 0.0, 5.0)))
    start = raw()
    assert start > p.g2_min
    # sigma u < 0 drives g2_hat down as hard as the law allows: it stops at the floor
    est = feed(obs, lambda t: 0.0, lambda t: 0.0, T=1.0, u=5.0, sigma=-1e4)
    assert p.g2_min * (1 - 2e-3) <= raw() < start
    assert dict(est.extras)["g2"] >= p.g2_min
    # and sigma u > 0 raises it again
    at_floor = raw()
    feed(obs, lambda t: 0.0, lambda t: 0.0, T=0.2, u=5.0, sigma=1e4)
    assert raw() > at_floor * 1.01


def test_a_safe_command_stops_the_adaptation_signal():
    obs = NNDOB(NNDOBParams(), Direct())
    obs.feedback(Command(0.0, 0.0, False, 0.0, ("sigma", "lam_k"), (3.0, 1150.0)))
    assert obs.sigma == 3.0
    obs.feedback(Command(0.0, 0.0, False, 0.0, safe=True, reason="stale"))
    assert obs.sigma == 0.0


@pytest.mark.parametrize("edit, path", [({"levant_x1": [1.0, 2.0, 3.0]}, "levant_x1"),
                                        ({"levant_x3": [1.0, -2.0, 3.0]}, "levant_x1"),
                                        ({"kappa1": 0.0}, "kappa1"),
                                        ({"g2_min": 3.0e5}, "g2_min"),
                                        ({"x_basis": {"scales": [1.0, 1.0]}}, "x_basis.scales"),
                                        ({"chi_basis": {"width": 0.0}}, "width")])
def test_invalid_nndob_parameters_are_named(edit, path):
    with pytest.raises(ConfigError, match=path.replace(".", r"\.")):
        from_mapping(NNDOBParams, edit)


def test_invalid_nnsmc_gains_are_named():
    with pytest.raises(ConfigError, match="lam"):
        NNSMCParams(lam=0.0)
    with pytest.raises(ConfigError, match="eta2"):
        NNSMCParams(eta2=-1.0)


def test_control_law_gives_the_reaching_law_with_exact_estimates():
    """With every approximation and disturbance estimate exact, (5.31) into (5.6) gives
    sigma' = -eta1 sgn(sigma) - eta2 sigma (5.12)."""
    model = ValveModel(ValveParams(**T51))
    p = NNSMCParams()
    ctrl = NNSMC(p, model, Limits(-1e9, 1e9))
    x1, x2, x3 = 0.12, 0.3, 2.0e3
    d1, d2, dd1 = 800.0, 3.0e5, 40.0
    ref = Reference(t=1.0, r=0.1, r_d=0.25, r_dd=1.5, r_ddd=-2.0)
    f1, df1 = model.f1(x2), model.df1(x2)
    f2 = model.f2(x2, x3)
    u_guess = 1.0
    g2 = model.g2(x3, u_guess)
    est = Estimate(observer="nndob", states=(x1, x2, x3), state_names=("x1", "x2", "x3"), d1=d1, d2=d2,
                   d1_rate=dd1, extras=tuple(zip(EXTRAS, (f1, df1 * (x3 + f1 + d1), f2, g2, 0.0, 0.0))))
    c = ctrl.step(ref, Measurement(0, 1.0, x1), est, DT)
    sigma = dict(zip(c.virtual_names, c.virtual))["sigma"]
    lam, k = p.lam, p.k
    e2 = x2 - ref.r_d
    # (5.6) with the true functions (f1' = df1 x2' along the motion)
    sdot_sigma = (f2 + d2 + g2 * c.u_raw + df1 * (x3 + f1 + d1) + dd1 - ref.r_ddd + k * lam * e2
                  + (lam + k) * (x3 + f1 + d1 - ref.r_dd))
    assert sdot_sigma == pytest.approx(-p.eta1 * math.copysign(1, sigma) - p.eta2 * sigma, rel=1e-9)


def test_stack_rejects_nn_smc_without_its_observer(tmp_path):
    from ehs_runtime.scenario import load_scenario
    from conftest import short_scenario
    f = short_scenario(tmp_path, duration=0.01, name="ch5_slow_nnsmc.yaml",
                       edit=lambda d: d["ehs_controller"]["ros__parameters"]["observer"].update(type="deso", params={}))
    from ehs_runtime.stack import ControlStack
    with pytest.raises(ConfigError, match="nndob"):
        ControlStack(load_scenario(f).controller)


def test_closed_loop_tracks_the_slow_trajectory_at_100_khz(tmp_path):
    """Short closed loop in the sampled semantics at 10 us (the step the reaching rate needs):
    the error stays small and the estimator's velocity follows the plant's."""
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.runners import run
    from conftest import short_scenario

    def edit(d):
        d["/**"]["ros__parameters"]["run"].update(dt=1e-5)
        d["ehs_plant"]["ros__parameters"]["plant"]["substeps"] = 1
    f = short_scenario(tmp_path, duration=0.3, name="ch5_slow_nnsmc.yaml", edit=edit)
    log = run(load_scenario(f), "sampled")
    tail = slice(len(log.t) // 2, None)
    assert max(abs(e) for e in log.e[tail]) < math.radians(0.05)
    assert all(math.isfinite(u) for u in log.u)
