"""Each observer's own behaviour, on signals and plants whose answer is known."""
import math

import pytest

from conftest import DT, LinearModel, run_linear

from ehs_core.params import ConfigError
from ehs_core.signals import Measurement
from ehs_observers.dob import DOBParams, DualDOB
from ehs_observers.eso import DESOParams, DualESO, ESOParams, SingleESO
from ehs_observers.desmo import DESMOParams, DualESMO
from ehs_observers.levant import Levant, LevantParams
from ehs_observers.ude import UDE, UDEParams



def test_levant_is_exact_on_polynomials_up_to_its_order():
    for gains, poly in (((5.0, 5.0, 10.0), (0.3, 0.5, 0.2)),                 # order 2, quadratic
                        ((10.0, 10.0, 10.0, 20.0), (0.1, -0.4, 0.3, 0.05))):  # order 3, cubic
        obs = Levant(LevantParams(gains=gains, substeps=4), None)
        f = lambda t: sum(c * t ** i for i, c in enumerate(poly))
        df = lambda t: sum(i * c * t ** (i - 1) for i, c in enumerate(poly) if i)
        ddf = lambda t: sum(i * (i - 1) * c * t ** (i - 2) for i, c in enumerate(poly) if i > 1)
        errs = []
        for k in range(8001):
            t = k * DT
            e = obs.step(Measurement(k=k, t=t, angle=f(t)), 0.0, DT)
            if t > 6.0:
                errs.append((abs(e.states[1] - df(t)), abs(e.states[2] - ddf(t))))
        # |f'| reaches ~6 here; 1e-4 is ~2e-5 of it (theory: O(L tau^n) for the first derivative)
        assert max(a for a, _ in errs) < 1e-4, (gains, max(errs))
        # the sampled differentiator's accuracy is O(lambda_n tau) on the highest derivative
        assert max(b for _, b in errs) < 5e-3, (gains, max(errs))


def test_levant_cannot_follow_a_signal_beyond_its_lipschitz_gain():
    """The same differentiator on a fast sine (|f'''| >> lambda_3) does not converge: the test can fail."""
    obs = Levant(LevantParams(gains=(5.0, 5.0, 10.0)), None)
    w = 20.0
    err = 0.0
    for k in range(5001):
        t = k * DT
        e = obs.step(Measurement(k=k, t=t, angle=math.sin(w * t)), 0.0, DT)
        if t > 4.0:
            err = max(err, abs(e.states[1] - w * math.cos(w * t)))
    assert err > 1.0


def test_dual_eso_recovers_constant_disturbances():
    obs = DualESO(DESOParams(omega1=100.0, omega2=100.0, substeps=2), LinearModel())
    est, x = run_linear(obs, d1=100.0, d2=1000.0)
    assert est.d1 == pytest.approx(100.0, rel=1e-3)
    assert est.d2 == pytest.approx(1000.0, rel=1e-3)
    assert est.state("x2") == pytest.approx(x[1], abs=1e-3)


def test_single_eso_recovers_the_matched_disturbance_from_position_only():
    obs = SingleESO(ESOParams(omega=100.0, substeps=2), LinearModel())
    est, x = run_linear(obs, d1=0.0, d2=1000.0)
    assert est.d2 == pytest.approx(1000.0, rel=1e-3)
    assert est.state("x3") == pytest.approx(x[2], rel=1e-3)
    assert math.isnan(est.d1)                      # it does not estimate d1


def test_dual_dob_recovers_constant_disturbances():
    obs = DualDOB(DOBParams(l1=100.0, l2=100.0, levant_gains=(50.0, 50.0, 100.0), substeps=4), LinearModel())
    est, _ = run_linear(obs, d1=100.0, d2=1000.0)
    assert est.d1 == pytest.approx(100.0, rel=2e-2)
    assert est.d2 == pytest.approx(1000.0, rel=2e-2)


def test_ude_recovers_constant_disturbances():
    obs = UDE(UDEParams(T1=0.01, T2=0.01, levant_gains=(50.0, 50.0, 100.0), substeps=4), LinearModel())
    est, _ = run_linear(obs, d1=100.0, d2=1000.0)
    assert est.d1 == pytest.approx(100.0, rel=2e-2)
    assert est.d2 == pytest.approx(1000.0, rel=2e-2)


def test_esmo_sliding_variable_reaches_its_boundary_layer():
    p = DESMOParams(omega1=100.0, omega2=100.0, eta1=1.0, eta2=2e4, eps1=1e-3, eps2=10.0, substeps=2)
    obs = DualESMO(p, LinearModel())
    est, x = run_linear(obs, d1=100.0, d2=1000.0)
    ex = dict(est.extras)
    assert abs(ex["sliding_e1"]) < p.eps1          # inside the layer: tanh is in its linear part
    assert abs(ex["sliding_e3"]) < p.eps2
    assert est.d1 == pytest.approx(100.0, rel=1e-2)
    assert est.d2 == pytest.approx(1000.0, rel=1e-2)


@pytest.mark.parametrize("make, field", [
    (lambda: ESOParams(omega=-1.0), "omega"),
    (lambda: DESOParams(omega2=0.0), "omega2"),
    (lambda: DESMOParams(eps1=0.0), "eps1"),
    (lambda: DESMOParams(eta2=-5.0), "eta2"),
    (lambda: DOBParams(l1=0.0), "l1"),
    (lambda: LevantParams(gains=(1.0,)), "gains"),
    (lambda: LevantParams(gains=(1.0, -2.0, 3.0)), "gains"),
    (lambda: UDEParams(T1=0.0), "T1"),
])
def test_invalid_gains_raise_clear_errors(make, field):
    with pytest.raises(ConfigError) as e:
        make()
    assert e.value.path == field


def test_eso_dob_cannot_separate_a_constant_d1_from_x3_on_position_only():
    """From position alone a constant d1 is indistinguishable from x3: (7.2) converges to
    x3_hat = x3 + d1 and xe1_hat = d2 + b d1, and (7.17), which runs on those estimates, sees
    d1_hat -> 0.  (Theorem 7-2 assumes an accurate x3_hat; see docs/eha_parameters.md.)"""
    from ehs_observers.eso_dob import EsoDob, EsoDobParams
    obs = EsoDob(EsoDobParams(omega1=100.0, omega2=60.0, substeps=2), LinearModel())
    est, x = run_linear(obs, d1=100.0, d2=1000.0, T=6.0)
    assert est.state("x3") == pytest.approx(x[2] + 100.0, rel=1e-3)
    assert est.d2 == pytest.approx(1000.0 + LinearModel.b * 100.0, rel=1e-3)
    assert abs(est.d1) < 1.0
    assert est.state("x2") == pytest.approx(x[1], abs=1e-3)      # the velocity is still right


def test_eso_without_dob_reports_no_mismatched_estimate():
    from ehs_observers.eso_dob import EsoDob, EsoDobParams
    obs = EsoDob(EsoDobParams(use_dob=False), LinearModel())
    est, _ = run_linear(obs, d1=0.0, d2=1000.0, T=2.0)
    assert math.isnan(est.d1)
    assert est.d2 == pytest.approx(1000.0, rel=1e-2)
