"""Model derivatives against hand-computed values, reduced-vs-physical consistency, RK4 order."""
import math

import pytest

from ehs_core.files import load_param_set
from ehs_core.integrators import rk4
from ehs_core.models import EHAModel, EHAParams, ValveModel


@pytest.fixture
def valve():
    return ValveModel(load_param_set("table_3_1", "valve"))


def test_valve_derivatives_hand_computed(valve):
    # Table 3-1, x = (0.1 rad, 0.5 rad/s, 1000 rad/s^2), u = 2 V.
    # f1 = -B/J x2 = -90/0.2*0.5 = -225                      -> x2' = 1000 - 225 = 775
    # 4 D_m^2 beta/(J V_t) = 4*(5.8e-5)^2*7e8/(0.2*1.16e-4) = 406000 -> -203000
    # 4 beta C_t / V_t = 4*7e8*1e-12/1.16e-4 = 24.1379...   -> -24137.93
    # g2 = 4 D_m beta k_t/(J V_t) * sqrt(1e7 - 0.2/5.8e-5*1000) = 83.7835... * 2559.63... = 214453.78
    # x3' = -227137.93 + 2 * 214453.78 = 201769.63
    d = valve.derivatives(0.0, (0.1, 0.5, 1000.0), 2.0)
    assert d[0] == 0.5
    assert d[1] == pytest.approx(775.0, rel=1e-12)
    assert d[2] == pytest.approx(201769.63185620293, rel=1e-9)
    assert valve.g2(1000.0, 2.0) == pytest.approx(214453.78144534284, rel=1e-9)


def test_valve_sign_of_u_selects_the_orifice(valve):
    # u < 0: sqrt(P_s + J/D_m x3)                                     (2.5)
    d = valve.derivatives(0.0, (0.0, 0.5, 1000.0), -3.0)
    assert d[2] == pytest.approx(-1148882.2429963944, rel=1e-9)
    # u = 0: sign(0) = 0 and no valve flow
    assert valve.derivatives(0.0, (0.0, 0.0, 0.0), 0.0) == (0.0, 0.0, 0.0)


def test_valve_disturbances_enter_as_in_2_6(valve):
    a = valve.derivatives(0.0, (0.0, 0.5, 1000.0), 2.0)
    b = valve.derivatives(0.0, (0.0, 0.5, 1000.0), 2.0, d1=1500.0, d2=1e6)
    assert b[1] - a[1] == pytest.approx(1500.0)
    assert b[2] - a[2] == pytest.approx(1e6)


def test_an_external_torque_enters_the_valve_model_as_minus_tau_over_j(valve):
    """V-8: one disturbance interface for both plants; tau = 0 leaves (2.6) unchanged to the bit."""
    x = (0.0, 0.5, 1000.0)
    a = valve.derivatives(0.0, x, 2.0, 10.0, 20.0)
    assert valve.derivatives(0.0, x, 2.0, 10.0, 20.0, 0.0) == a
    b = valve.derivatives(0.0, x, 2.0, 10.0, 20.0, 3.0)
    assert b[0] == a[0] and b[2] == a[2]
    assert b[1] - a[1] == pytest.approx(-3.0 / valve.params.J)


def test_valve_ch5_friction_hand_computed():
    m = ValveModel(load_param_set("table_5_1", "valve"))
    # tau_f(0.01) = 90*0.01 + (35 + 40 e^{-1}) tanh(1) = 0.9 + 49.715... * 0.76159... ; f1 = -tau_f / 0.2
    assert m.f1(0.01) == pytest.approx(-193.8139437907475, rel=1e-12)
    assert m.f1(-0.01) == pytest.approx(193.8139437907475, rel=1e-12)


def test_valve_pressures_roundtrip(valve):
    angle, p1, p2 = valve.outputs((0.3, 0.0, 2000.0))
    assert angle == 0.3
    assert p1 + p2 == pytest.approx(1e7)
    assert valve.x3_from_pressures(p1, p2) == pytest.approx(2000.0, rel=1e-12)


def test_eha_derivatives_hand_computed():
    m = EHAModel(load_param_set("table_6_1", "eha"))
    # Table 6-1, phi = 0.2, phi' = 0.1, P1 = 3 MPa, P2 = 1 MPa, pump 100 rad/s, no load, valves closed.
    # S_f = tanh(10) - tanh(0.5); phi'' = (D_A*2e6 - 50*0.1 - 45 S_f)/0.15
    # P1' = beta/(V01 + D_A phi) (D_P w - C_t 2e6 - D_A phi'), P2' likewise (2.10)-(2.12)
    d = m.derivatives(0.0, (0.2, 0.1, 3e6, 1e6, 0.0), 100.0)
    assert d[0] == 0.1
    assert d[1] == pytest.approx(-116.77551825197156, rel=1e-12)
    assert d[2] == pytest.approx(-831206598.3653331, rel=1e-12)
    assert d[3] == pytest.approx(527683134.58262354, rel=1e-12)


def test_eha_reduced_model_matches_physical_model():
    """(2.16) is (2.9)-(2.14) in thesis coordinates when the valves are closed and J = J_A."""
    m = EHAModel(load_param_set("table_6_1", "eha"))
    for x, u in (((0.2, 0.1, 3e6, 1e6, 0.0), 100.0), ((-0.4, -0.3, 2e6, 2.5e6, 0.0), -50.0),
                 ((1.0, 0.02, 5e6, 4e6, 0.0), 0.0)):
        d = m.derivatives(0.0, x, u)
        x1, x2, x3 = m.thesis_state(x)
        assert d[1] == pytest.approx(x3 + m.f2(x2), rel=1e-12)
        dx3 = m.x3_from_pressures(d[2], d[3])
        assert dx3 == pytest.approx(m.g3(x1) * u + m.f3(x1, x2, x3), rel=1e-9)


def test_eha_gravity_load_and_valves():
    p = load_param_set("table_6_1", "eha")
    from dataclasses import replace
    m = EHAModel(replace(p, m_load=21.0, r_drum=0.05))
    assert m.J_total == pytest.approx(0.15 + 21 * 0.05 ** 2)
    x0 = m.initial_state(0.1)
    d = m.derivatives(0.0, x0, 0.0)
    assert d[1] == pytest.approx(0.0, abs=1e-9)          # initial pressures hold the load at rest
    # anti-cavitation check valve feeds a chamber below tank pressure; relief vents one above setting
    q3, q4, q5, q6 = m.valve_flows(-1e5, 2e7)
    assert q5 > 0 and q6 == 0 and q4 > 0 and q3 == 0


def _order(model, x0, u, T, ns, nref=16384):
    """Observed order of RK4 from errors at n, 2n, 4n, ... steps against a fine reference."""
    f = lambda t, x: model.derivatives(t, x, u)
    ref = rk4(f, 0.0, x0, T, nref)
    scale = [max(abs(a), abs(b), 1e-30) for a, b in zip(x0, ref)]
    errs = []
    for n in ns:
        x = rk4(f, 0.0, x0, T, n)
        errs.append(max(abs(a - b) / s for a, b, s in zip(x, ref, scale)))
    return [math.log2(errs[i] / errs[i + 1]) for i in range(len(ns) - 1)]


def test_rk4_is_fourth_order_on_valve(valve):
    orders = _order(valve, (0.0, 0.1, 500.0), 1.5, 0.02, (32, 64, 128, 256))
    assert all(3.8 < o < 4.3 for o in orders), orders


def test_rk4_is_fourth_order_on_valve_with_friction():
    m = ValveModel(load_param_set("table_5_1", "valve"))
    orders = _order(m, (0.0, 0.3, 500.0), 1.5, 0.02, (32, 64, 128, 256))
    assert all(3.8 < o < 4.3 for o in orders), orders


def test_rk4_is_fourth_order_on_eha():
    # Coulomb friction S_f is stiff at zero speed (slope tau1 = 100 s/rad), where RK4 needs
    # h < ~90 us to be in its asymptotic range; the order is measured on the smooth part.
    from dataclasses import replace
    m = EHAModel(replace(load_param_set("table_6_1", "eha"), A_f=0.0))
    orders = _order(m, (0.1, 0.5, 3.0e6, 1.0e6, 0.0), 200.0, 0.02, (32, 64, 128, 256))
    assert all(3.8 < o < 4.3 for o in orders), orders


def test_rk4_order_check_detects_a_first_order_method():
    """The same measurement on explicit Euler gives ~1: the check can fail."""
    lam = -3.0

    def euler(n, T=1.0):
        x = 1.0
        for _ in range(n):
            x += T / n * lam * x
        return x
    exact = math.exp(lam)
    e = [abs(euler(n) - exact) for n in (64, 128)]
    assert 0.9 < math.log2(e[0] / e[1]) < 1.1
