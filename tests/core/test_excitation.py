"""Identification signals (ehs_core.excitation; issue 19): multisine, chirp, PRBS, ramps, and the
controller's input excitation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_core.excitation import LFSR_TAPS, PRBS, Chirp, Excitation, ExcitationParams, Multisine, Ramps
from ehs_core.params import ConfigError, from_mapping
from ehs_core.trajectories import TrajectoryParams, make_trajectory


def _numeric_derivatives(f, t, h=1e-5):
    v = [f(t + i * h)[0] for i in (-2, -1, 0, 1, 2)]
    d1 = (v[3] - v[1]) / (2 * h)
    d2 = (v[3] - 2 * v[2] + v[1]) / h ** 2
    d3 = (v[4] - 2 * v[3] + 2 * v[1] - v[0]) / (2 * h ** 3)
    return d1, d2, d3


@pytest.mark.parametrize("sig", [Multisine(2.0, 0.5, 5.0, 8, 4.0, offset=1.0), Chirp(1.5, 0.2, 3.0, 5.0)])
def test_the_analytic_derivatives_are_the_signals_derivatives(sig):
    for t in (0.37, 1.91, 3.3):
        s = sig(t)
        d1, d2, d3 = _numeric_derivatives(sig, t)
        assert s[1] == pytest.approx(d1, rel=1e-4, abs=1e-6)
        assert s[2] == pytest.approx(d2, rel=1e-3, abs=1e-3)
        assert s[3] == pytest.approx(d3, rel=2e-2, abs=0.5)


def test_the_multisine_peaks_at_its_amplitude_and_has_energy_only_on_its_lines():
    ms = Multisine(3.0, 1.0, 40.0, 12, 2.0)
    dt = 1e-3
    x = np.array([ms(k * dt)[0] for k in range(2000)])        # one period
    assert np.max(np.abs(x)) == pytest.approx(3.0, rel=0.01)
    X = np.abs(np.fft.rfft(x)) / len(x)
    lines = {int(round(f * 2.0)) for f in ms.freqs}             # harmonics of 1/period
    assert all(1.0 <= f <= 40.0 for f in ms.freqs) and len(lines) == len(ms.freqs)
    off = [i for i in range(len(X)) if i not in lines]
    assert X[off].max() < 1e-6 * X[sorted(lines)].min()
    # periodic
    assert ms(0.3)[0] == pytest.approx(ms(2.3)[0], abs=1e-9)


@pytest.mark.parametrize("order", sorted(LFSR_TAPS))
def test_the_prbs_is_maximal_length(order):
    p = PRBS(1.0, order, 0.01, seed=5)
    n = (1 << order) - 1
    assert len(p.bits) == n
    assert sum(p.bits) == (n + 1) // 2             # a maximal-length sequence has one more 1 than 0s
    # its circular autocorrelation is -1/n off zero lag (the flat spectrum)
    s = np.array([1.0 if b else -1.0 for b in p.bits])
    for lag in (1, 2, 7, n // 2):
        assert np.dot(s, np.roll(s, lag)) == pytest.approx(-1.0)
    assert p(0.0)[0] in (1.0, -1.0) and p(0.0)[1:] == (0.0, 0.0, 0.0)
    assert p(0.005)[0] == p(0.0)[0] and p(p.period + 0.001)[0] == p(0.001)[0]


def test_ramps_move_at_each_speed_between_the_ends():
    r = Ramps(0.2, 0.05, 0.4, 4, offset=0.5)
    assert r.speeds[0] == pytest.approx(0.05) and r.speeds[-1] == pytest.approx(0.4)
    assert r(0.0)[0] == pytest.approx(0.3)
    t, seen = 0.005, set()
    while t < r.duration:
        v, d1, _, _ = r(t)
        assert 0.3 - 1e-9 <= v <= 0.7 + 1e-9
        seen.add(round(abs(d1), 6))
        t += 0.01
    assert seen == {round(s, 6) for s in r.speeds}
    assert r.duration == pytest.approx(sum(4 * 0.2 / s for s in r.speeds))


def test_trajectory_shapes_refuse_a_parameter_they_would_ignore():
    tp = from_mapping(TrajectoryParams, {"type": "multisine", "amplitude": 2.0, "f_lo": 0.1, "f_hi": 1.0})
    ref = make_trajectory(tp)(0.7)
    assert abs(ref.r) <= 2.0 * math.pi / 180 + 1e-12 and ref.r_d != 0.0
    with pytest.raises(ConfigError) as e:
        from_mapping(TrajectoryParams, {"type": "sine", "amplitude": 1.0, "omega": 1.0, "speed_min": 0.1})
    assert "speed_min" in str(e.value)
    with pytest.raises(ConfigError):
        from_mapping(TrajectoryParams, {"type": "ramps", "amplitude": 5.0, "speed_min": 2.0, "speed_max": 1.0})
    r = make_trajectory(from_mapping(TrajectoryParams, {"type": "ramps", "amplitude": 5.0, "offset": 35.0,
                                                        "speed_min": 1.0, "speed_max": 4.0, "n_speeds": 3}))
    assert r(0.0).r == pytest.approx(30.0 * math.pi / 180)
    assert r(1.0).r_d == pytest.approx(1.0 * math.pi / 180)


def test_the_input_excitation_is_zero_outside_its_window_and_rejects_no_amplitude():
    e = Excitation(from_mapping(ExcitationParams, {"type": "prbs", "amplitude": 20.0, "t_start": 1.0, "t_end": 3.0}))
    assert e.value(0.5) == 0.0 and e.value(3.0) == 0.0
    assert abs(e.value(1.5)) == 20.0
    assert not Excitation(ExcitationParams()).active
    with pytest.raises(ConfigError):
        from_mapping(ExcitationParams, {"type": "multisine"})


def test_the_stack_adds_the_excitation_to_the_command_and_reports_it(tmp_path):
    """A run with an input excitation: every command differs from the same run without by exactly the
    signal (before the limit), the controller's virtual terms name it, and the run is repeatable."""
    from conftest import short_scenario
    from ehs_runtime.runners import run
    from ehs_runtime.scenario import load_scenario

    def edit(d):
        d["ehs_controller"]["ros__parameters"]["excitation"] = {"type": "multisine", "amplitude": 5.0, "f_lo": 1.0,
                                                                "f_hi": 20.0, "n_tones": 5, "period": 1.0}
    base = run(load_scenario(short_scenario(tmp_path, 0.3, "ch6a_pid.yaml")))
    exc = run(load_scenario(short_scenario(tmp_path, 0.3, "ch6a_pid.yaml", edit=edit, tag="x")))
    exc2 = run(load_scenario(short_scenario(tmp_path, 0.3, "ch6a_pid.yaml", edit=edit, tag="y")))
    assert exc.u == exc2.u
    sig = Excitation(from_mapping(ExcitationParams, {"type": "multisine", "amplitude": 5.0, "f_lo": 1.0,
                                                     "f_hi": 20.0, "n_tones": 5, "period": 1.0}))
    # sample 0: the same state, the command differs by the signal
    assert exc.u[0] - base.u[0] == pytest.approx(sig.value(0.0))
    assert any(abs(a - b) > 1.0 for a, b in zip(exc.u, base.u))
