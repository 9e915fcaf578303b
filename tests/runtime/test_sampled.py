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
    cls = OBSERVERS.resolve("ude")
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


# -- Ch. 3: the implicit (backward Euler) Levant differentiator -------------------------------------------

@pytest.mark.parametrize("gains", [(5.0, 5.0, 10.0), (3.0, 1.5, 1.1), (2.0, 4.0, 3.0, 20.0)])
@pytest.mark.parametrize("h", [1e-3, 1e-2])
def test_implicit_differentiator_solves_the_backward_euler_inclusion(gains, h):
    """z+ satisfies z_i+ = z_i + h v_i(z+, f+) for i < n and, for the last row, the set-valued sign:
    z_n+ = z_n - h l_n s with s = sign(sigma+) when sigma+ != 0 and s in [-1, 1] at sigma+ = 0."""
    import random
    from ehs_observers.levant import LevantCore
    core = LevantCore(gains)
    n = core.n
    rnd = random.Random(1)
    hits = {"on": 0, "off": 0}
    for _ in range(300):
        z = tuple(rnd.uniform(-1, 1) * 10.0 ** rnd.uniform(-6, 0) for _ in range(n + 1))
        pred = sum(h ** j * z[j] for j in range(n + 1))
        if rnd.random() < 0.3:                              # inside the sliding set's reach
            f = pred - rnd.uniform(-0.9, 0.9) * h ** (n + 1) * core.nonrecursive_gains()[-1]
        else:
            f = z[0] + rnd.uniform(-1, 1) * 10.0 ** rnd.uniform(-10, -1)
        zn = core.implicit_step(z, f, h)
        b, top = pred - f, h ** (n + 1) * core.nonrecursive_gains()[-1]
        if top < abs(b) < 2.0 * top:
            continue                                        # sigma+ below the rounding of z_0 + f: either test
        if abs(b) <= top:
            assert zn[0] == f
            hits["on"] += 1
            s = (z[n] - zn[n]) / (h * gains[-1])
            assert -1.0 - 1e-9 <= s <= 1.0 + 1e-9
            for i in range(n):                              # on the sliding set the rates are z_(i+1)+
                assert zn[i] == pytest.approx(z[i] + h * zn[i + 1], rel=1e-9, abs=1e-11)
        else:
            hits["off"] += 1
            v = core.v(zn, f)
            for i in range(n + 1):
                assert zn[i] == pytest.approx(z[i] + h * v[i], rel=1e-8, abs=1e-11)
    assert hits["on"] and hits["off"], hits                # both branches exercised


def test_implicit_differentiator_converges_to_the_continuous_form_and_does_not_chatter():
    """On f = sin t the implicit differentiator at a small step agrees with RK4 of (3.1); at a coarse
    step its second-derivative state z_2 is smooth where the explicit Euler step chatters."""
    from ehs_core.integrators import rk4
    from ehs_observers.levant import LevantCore
    core = LevantCore((3.0, 1.5, 1.1))                     # Levant's gains for L = 1
    za = zi = (0.0, 1.0, 0.0)
    h = 1e-4
    for k in range(1, 30001):
        t = k * h
        za = rk4(lambda tau, z: tuple(core.v(z, math.sin(t - h + tau))), 0.0, za, h, 1)
        zi = core.implicit_step(zi, math.sin(t), h)
    assert zi[1] == pytest.approx(za[1], abs=1e-3) and zi[1] == pytest.approx(math.cos(3.0), abs=1e-3)
    h = 1e-2
    ze = zi = (0.0, 1.0, 0.0)
    rough = {"euler": 0.0, "implicit": 0.0}
    prev = {"euler": [], "implicit": []}
    for k in range(1, 1001):
        t = k * h
        ze = tuple(a + h * b for a, b in zip(ze, core.v(ze, math.sin(t - h))))
        zi = core.implicit_step(zi, math.sin(t), h)
        for key, z in (("euler", ze), ("implicit", zi)):
            prev[key].append(z[2])
            if k > 500:
                p = prev[key]
                rough[key] = max(rough[key], abs(p[-1] - 2.0 * p[-2] + p[-3]))
    assert rough["euler"] > 10.0 * rough["implicit"], rough


def test_dob_bc_at_1khz_is_closer_to_its_design_with_the_implicit_differentiator():
    """DOB-BC (Ch. 3) sampled at 1 kHz in the mismatched-disturbance phase (d1 from 20 s; window 20-30 s):
    the implicit differentiator halves the loss of the explicit RK4 form (docs/sampled.md: neither
    reaches 1.25x at 1 kHz)."""
    s = load_scenario(find_config("scenarios/ch3_dob_bc.yaml"))
    run_p = dataclasses.replace(s.plant.run, duration=30.0, window_t0=20.0, window_t1=30.0)
    s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, run=run_p),
                            controller=dataclasses.replace(s.controller, run=run_p))
    assert s.controller.observer_params.discretization == "imex"
    cont = _m_e(s, "continuous")
    best = _m_e(s, "sampled")
    expl = _m_e(explicit_forms(s), "sampled")
    assert best < 0.6 * expl and best > cont, (cont, best, expl)


def test_hold_semantics_integrates_vector_state_observers():
    """The hold run of ./ehs sampled on NN-DOB SMC (Ch. 5), whose observer state is a numpy vector
    (the network's weights): integrated with the plant like the tuple-state observers."""
    s = load_scenario(find_config("scenarios/ch5_slow_nnsmc.yaml"))
    run_p = dataclasses.replace(s.plant.run, duration=0.05, window_t0=0.0, window_t1=0.05)
    s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, run=run_p),
                            controller=dataclasses.replace(s.controller, run=run_p))
    hold, sampled = run(s, "hold"), run(s, "sampled")
    assert len(hold.e) == len(sampled.e) == 51
    assert all(math.isfinite(v) for v in hold.e + hold.u)
    assert max(abs(a - b) for a, b in zip(hold.e, sampled.e)) < 1e-2      # same loop, other observer step


@pytest.mark.parametrize("sigma", [0.0, 1e-4, -0.3, 0.999, 1.001, -50.0, 2e3])
@pytest.mark.parametrize("h", [1e-3, 1e-4])
def test_implicit_reaching_law_solves_its_inclusion(sigma, h):
    """v = eta1 s + eta2 sigma+ with sigma+ = sigma - h v and s in Sgn(sigma+) (NN-DOB SMC's sampled form)."""
    from ehs_controllers.nnsmc import implicit_reaching
    eta1, eta2 = 1000.0, 4.1e4
    v = implicit_reaching(sigma, eta1, eta2, h)
    sp = sigma - h * v
    s = (v - eta2 * sp) / eta1
    if abs(sp) > 1e-12 * (1 + abs(sigma)):
        assert s == pytest.approx(math.copysign(1.0, sp), abs=1e-9)
        assert math.copysign(1.0, sp) == math.copysign(1.0, sigma)      # no overshoot through the surface
    else:
        assert -1.0 - 1e-9 <= s <= 1.0 + 1e-9
    # as h -> 0 it is the continuous law (5.31)
    if sigma:
        assert implicit_reaching(sigma, eta1, eta2, 1e-12) == pytest.approx(
            eta1 * math.copysign(1.0, sigma) + eta2 * sigma, rel=1e-6)


def test_the_continuous_semantics_evaluates_static_laws_at_dt_zero():
    """A static controller's sampled-data form must not leak into the continuous semantics: with
    ``discretization: implicit`` NN-DOB SMC's continuous run is the explicit law's, command for command."""
    s = load_scenario(find_config("scenarios/ch5_slow_nnsmc.yaml"))
    run_p = dataclasses.replace(s.plant.run, duration=0.02, window_t0=0.0, window_t1=0.02)
    s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, run=run_p),
                            controller=dataclasses.replace(s.controller, run=run_p))
    imp = dataclasses.replace(s, controller=dataclasses.replace(
        s.controller, controller_params=dataclasses.replace(s.controller.controller_params, discretization="implicit")))
    assert run(imp, "continuous").u == run(s, "continuous").u
    assert run(imp, "sampled").u != run(s, "sampled").u
