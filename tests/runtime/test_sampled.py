"""Issue 15: sampled-data forms of the observers (docs/sampled.md)."""
from __future__ import annotations

import dataclasses
import math

import pytest

from ehs_core.files import find_config
from ehs_core.integrators import solve_tanh
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_core.params import ConfigError
from ehs_core.registry import OBSERVERS
from ehs_core.signals import Measurement
from ehs_runtime.runners import run
from ehs_runtime.scenario import load_scenario
from ehs_tools.reproduce import explicit_forms


@pytest.mark.parametrize("b, c, k", [(0.0, 1.0, 100.0), (3e-3, 0.3, 100.0), (-2.0, 0.3, 100.0), (5e-5, 1.0, 2000.0),
                                     (1.0, 0.0, 50.0), (-7e-4, 20.0, 1e4), (1e3, 1e3, 1e3)])
def test_solve_tanh_solves_its_equation(b, c, k):
    x = solve_tanh(b, c, k)
    assert abs(x + c * math.tanh(k * x) - b) <= 1e-12 * (1.0 + abs(b) + c)
    assert b - c <= x <= b + c


def _bench_model():
    s = load_scenario(find_config("scenarios/ch7_case1_deso_ofrc.yaml"))
    return s.controller.nominal.model


def test_eha_model_declares_its_steep_friction_and_solves_it_implicitly():
    m = _bench_model()
    p = m.params
    for x2 in (-0.5, -1e-3, 0.0, 2e-3, 0.3):
        # the stiff part plus the rest is f_mech
        rest = -(p.B * x2 - p.A_f * math.tanh(p.tau2 * x2)) / p.J_A
        assert m.f_mech_stiff(0.0, x2) + rest == pytest.approx(m.f_mech(0.0, x2), rel=1e-12, abs=1e-9)
    h = 1e-3
    for b in (-0.1, -1e-3, 0.0, 4e-3, 0.2):
        x = m.solve_mech_implicit(0.0, b, h)
        assert x == pytest.approx(b + h * m.f_mech_stiff(0.0, x), abs=1e-12)


def _open_loop(obs_name, params, h, n, signal):
    """The observer fed the measured angle of a known motion (no input); returns x2_hat per sample."""
    model = _bench_model()
    cls = OBSERVERS.resolve(obs_name)
    base = load_scenario(find_config("scenarios/ch7_case1_deso_ofrc.yaml" if obs_name == "eso_dob"
                                     else "scenarios/ch6a_esmobc.yaml")).controller.observer_params
    o = cls(dataclasses.replace(base, **params), model)
    out = []
    for k in range(n + 1):
        t = k * h
        est = o.step(Measurement(k=k, t=t, angle=signal(t), p1=2e6, p2=2e6), 0.0, h)
        out.append(est.state("x2"))
    return out


@pytest.mark.parametrize("obs", ["eso_dob", "esmo"])
def test_imex_observer_is_consistent_with_the_continuous_form(obs):
    """At a small step the implicit-explicit form and RK4 of the continuous form agree (both converge
    to the same ODE); the slow sine crosses zero velocity, where the friction is steep."""
    sig = lambda t: 0.05 * math.sin(2.0 * t)
    h, n = 2e-5, 50_000                                # 1 s
    a = _open_loop(obs, {"discretization": "rk4"}, h, n, sig)
    b = _open_loop(obs, {"discretization": "imex"}, h, n, sig)
    err = max(abs(x - y) for x, y in zip(a[n // 2:], b[n // 2:]))
    assert err < 0.02 * 0.1                             # 2 % of the velocity amplitude


@pytest.mark.parametrize("obs", ["eso_dob", "esmo"])
def test_imex_observer_stays_smooth_at_1khz_where_rk4_chatters(obs):
    """The velocity estimate at 1 kHz across velocity reversals: RK4 of the steep friction (slope
    3e4 1/s at h = 1 ms) leaves its stability region and the estimate chatters from sample to sample
    (second difference of x2_hat); the implicit-explicit form does not."""
    sig = lambda t: 0.05 * math.sin(2.0 * t)
    h, n = 1e-3, 3000
    rough = {}
    for d in ("rk4", "imex"):
        x2 = _open_loop(obs, {"discretization": d}, h, n, sig)
        rough[d] = max(abs(x2[i + 1] - 2.0 * x2[i] + x2[i - 1]) for i in range(1001, n))
    assert rough["rk4"] > 0.05, rough
    assert rough["imex"] < 1e-4, rough


def test_imex_on_an_observer_without_it_is_a_clear_config_error():
    model = _bench_model()
    cls = OBSERVERS.resolve("levant")
    with pytest.raises(ConfigError, match="discretization.*no implicit-explicit form"):
        cls(dataclasses.replace(cls.Params(), discretization="imex"), model)


def test_explicit_forms_pins_every_discretization_at_its_first_choice():
    s = load_scenario(find_config("scenarios/ch6a_esmobc.yaml"))
    assert s.controller.observer_params.discretization == "imex"
    assert explicit_forms(s).controller.observer_params.discretization == "rk4"
    pid = load_scenario(find_config("scenarios/ch6a_pid.yaml"))
    assert explicit_forms(pid) == pid                   # nothing to pin


def _m_e(s, sem):
    log = run(s, sem)
    return tracking_metrics(log.t, log.e, *s.plant.run.window).scaled(RAD2DEG).M_e


@pytest.mark.parametrize("name", ["ch7_case1_deso_ofrc", "ch6a_esmobc"])
def test_the_proposed_bench_controllers_keep_their_accuracy_at_1khz(name):
    """DESO-OFRC and ESMOBC sampled at 1 kHz with the default (implicit-explicit) observer stay within
    1.25x of the continuous design over the scenario's window; the explicit forms do not (the bug)."""
    s = load_scenario(find_config(f"scenarios/{name}.yaml"))
    cont = _m_e(s, "continuous")
    best = _m_e(s, "sampled")
    expl = _m_e(explicit_forms(s), "sampled")
    assert best <= 1.25 * cont, (cont, best, expl)
    assert expl > 1.25 * cont, (cont, best, expl)
