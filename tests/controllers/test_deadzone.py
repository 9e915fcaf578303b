"""The pump drive's dead zone and its compensation (issue 19, ehs_core.deadzone; docs/deadzone.md)."""
from __future__ import annotations

import math

import pytest
import yaml

from ehs_core.deadzone import DeadZoneCompensator, FlowDeadBand, dead_zone, smooth_inverse


def test_the_smooth_inverse_undoes_the_dead_zone_away_from_zero_and_is_continuous_at_it():
    b, eps = 30.0, 1.0
    for u in (-200.0, -50.0, -10.0, 10.0, 50.0, 200.0):
        assert dead_zone(smooth_inverse(u, b, eps), b) == pytest.approx(u, abs=1e-6)
    # continuous through 0 (no jump from -b to +b between two samples)
    us = [i * 1e-3 for i in range(-2000, 2001)]
    cs = [smooth_inverse(u, b, eps) for u in us]
    assert max(abs(c2 - c1) for c1, c2 in zip(cs, cs[1:])) < 0.05
    assert dead_zone(5.0, 0.0) == 5.0 and dead_zone(-20.0, 30.0) == 0.0 and dead_zone(-40.0, 30.0) == -10.0


def _plant(tmp_path, dead_band, end=-1.0, duration=10.0):
    from conftest import short_scenario
    from ehs_runtime.plant import PlantSimulator
    from ehs_runtime.scenario import load_scenario

    def edit(d):
        d["ehs_plant"]["ros__parameters"]["plant"].update(dead_band=dead_band, dead_band_end=end)
    scn = load_scenario(short_scenario(tmp_path, duration, "ch6a_esmobc.yaml", edit=edit))
    return PlantSimulator(scn.plant), scn


def test_the_simulated_drive_delivers_the_dead_zone_of_the_command(tmp_path):
    """Below the dead band the pump does not turn (the pressures stay); above it delivers u - b."""
    sim, _ = _plant(tmp_path, 31.4)
    p0 = sim.x[2]
    for _ in range(200):
        sim.advance(25.0)                                   # inside the dead band
    assert abs(sim.x[2] - p0) < 0.1 * abs(p0)              # only the rest state's own settling
    sim2, _ = _plant(tmp_path, 31.4)
    ref2, _ = _plant(tmp_path, 0.0)
    for _ in range(300):
        sim2.advance(131.4)
        ref2.advance(100.0)
    assert sim2.x == pytest.approx(ref2.x, rel=1e-9)


@pytest.mark.parametrize("end", [-1.0, 62.8])
def test_the_flow_estimate_finds_the_drives_dead_band_and_follows_its_drift(tmp_path, end):
    """Open loop on the simulated drive (encoder quantisation and the transmitters' noise as the
    scenario has them): the estimate from the delivered flow converges on the dead band in force."""
    sim, scn = _plant(tmp_path, 31.4, end, duration=10.0)
    est = FlowDeadBand(scn.plant.nominal.params, 0.0, 1.0, 157.0, 1.0)
    u, dt = 150.0, 1e-3
    for k in range(10000):
        m = sim.measure()
        est.step(m.angle, m.p1, m.p2, u if k else 0.0, dt)
        sim.advance(u)
    # a first-order filter follows a ramp one time constant (1 s) behind
    truth = 31.4 if end < 0 else 31.4 + (end - 31.4) * (sim.t - 1.0) / 10.0
    assert est.b == pytest.approx(truth, rel=0.02), (est.b, truth)


def _me(tmp_path, name, plant=None, output=None, tag=""):
    from conftest import write_doc, load_doc
    from ehs_core.metrics import RAD2DEG, tracking_metrics
    from ehs_runtime.runners import run_offline
    from ehs_runtime.scenario import load_scenario
    d = load_doc(name)
    if plant:
        d["ehs_plant"]["ros__parameters"]["plant"].update(plant)
    if output:
        d["ehs_controller"]["ros__parameters"]["output"] = output
    f = write_doc(d, tmp_path / f"dz_{tag}_{name}")
    scn = load_scenario(f)
    log = run_offline(scn)
    return tracking_metrics(log.t, log.e, scn.plant.run.window_t0, scn.plant.run.window_t1).scaled(RAD2DEG).M_e


@pytest.mark.parametrize("name", ["ch6a_esmobc.yaml", "ch6a_pid.yaml", "ch6b_esmobc.yaml", "ch6b_pid.yaml",
                                  "ch6c_pid.yaml"])
def test_compensation_brings_the_ch6_cases_back_to_their_no_dead_band_accuracy(tmp_path, name):
    """Issue 19's Done-when: a dead band of 10 % of full speed (31.4 rad/s) compensated with the
    inverse brings M_e within 20 % of the no-dead-band value; with the dead band drifting to twice
    that over the run, the adaptive inverse does; the fixed one alone does not for ESMOBC.
    (Ch. 6 c) ESMOBC: the next test.)"""
    base = _me(tmp_path, name, tag="base")
    db = {"dead_band": 31.4}
    drift = {"dead_band": 31.4, "dead_band_end": 62.8}
    raw = _me(tmp_path, name, db, tag="raw")
    fixed = _me(tmp_path, name, db, {"dead_zone": "fixed", "dead_band": 31.4}, tag="fixed")
    adaptive = _me(tmp_path, name, drift, {"dead_zone": "adaptive", "dead_band": 31.4, "adapt_time": 1.0}, tag="ad")
    drift_fixed = _me(tmp_path, name, drift, {"dead_zone": "fixed", "dead_band": 31.4}, tag="dfix")
    print(f"\n{name}: M_e no dead band {base:.4f}, dead band {raw:.4f}, fixed {fixed:.4f}; drifting: fixed "
          f"{drift_fixed:.4f}, adaptive {adaptive:.4f} deg")
    assert raw > 1.1 * base                                   # the dead band costs accuracy
    assert abs(fixed - base) <= 0.2 * base
    assert abs(adaptive - base) <= 0.2 * base
    if "esmobc" in name:
        assert abs(drift_fixed - base) > 0.2 * base           # why the adaptive form is there


def test_the_fast_case_esmobc_gets_back_all_a_compensation_can_the_drives_lost_top_speed_it_cannot(tmp_path):
    """Ch. 6 c) ESMOBC asks for up to 304 of the pump's 314 rad/s.  A drive whose dead band is 31.4 rad/s
    (a DC motor's friction) also delivers at most 314 - 31.4 = 282.6 rad/s, and no command can give that
    back: compensated (fixed or adaptive), M_e equals the run without a dead band on a drive limited to
    282.6 rad/s, within 5 %.  (Here the uncompensated run is no worse: the lost top speed is all the dead
    band costs this case, the ESMO takes the rest as a lumped disturbance.)  docs/deadzone.md."""
    name = "ch6c_esmobc.yaml"
    base = _me(tmp_path, name, tag="base")
    top = _me(tmp_path, name, {"input_limit": 282.6}, tag="top")
    db = {"dead_band": 31.4}
    raw = _me(tmp_path, name, db, tag="raw")
    fixed = _me(tmp_path, name, db, {"dead_zone": "fixed", "dead_band": 31.4}, tag="fixed")
    adaptive = _me(tmp_path, name, db, {"dead_zone": "adaptive", "dead_band": 31.4, "adapt_time": 1.0}, tag="ad")
    print(f"\n{name}: M_e no dead band {base:.4f}, top speed 282.6 {top:.4f}, dead band {raw:.4f}, fixed "
          f"{fixed:.4f}, adaptive {adaptive:.4f} deg")
    assert top > 1.2 * base                                    # the lost top speed costs this trajectory
    assert abs(fixed - top) <= 0.05 * top and abs(adaptive - top) <= 0.05 * top
    assert raw >= 0.95 * top                                   # nothing does better than the drive's range


def test_the_shipped_drift_scenarios_run_as_documented():
    """config/scenarios/ch6a_*_drift*.yaml load, and only the _adaptive ones compensate."""
    from ehs_core.files import find_config
    from ehs_runtime.scenario import load_scenario
    for ctl in ("esmobc", "pid"):
        raw = load_scenario(find_config(f"scenarios/ch6a_{ctl}_drift.yaml"))
        ad = load_scenario(find_config(f"scenarios/ch6a_{ctl}_drift_adaptive.yaml"))
        assert raw.plant.plant.dead_band == ad.plant.plant.dead_band == 31.4
        assert raw.plant.plant.dead_band_end == 62.8
        assert raw.controller.output.dead_zone == "none" and ad.controller.output.dead_zone == "adaptive"


def test_the_adaptive_form_needs_the_pump_model(tmp_path):
    from conftest import short_scenario
    from ehs_core.params import ConfigError
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.stack import ControlStack

    def edit(d):
        d["ehs_controller"]["ros__parameters"]["output"] = {"dead_zone": "adaptive"}
    scn = load_scenario(short_scenario(tmp_path, 1.0, "ch5_slow_pid.yaml", edit=edit))
    with pytest.raises(ConfigError, match="adaptive"):
        ControlStack(scn.controller)


def test_the_estimate_is_published_with_the_controllers_terms_and_the_observer_sees_the_controllers_u(tmp_path):
    """The command sent is the compensated one; the observers get the controller's u (the model's
    input once compensated); b^ is the last 'virtual' term of the command."""
    from conftest import short_scenario
    from ehs_core.signals import Measurement
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.stack import ControlStack

    def edit(d):
        d["ehs_controller"]["ros__parameters"]["output"] = {"dead_zone": "fixed", "dead_band": 20.0}
    st = ControlStack(load_scenario(short_scenario(tmp_path, 1.0, "ch6a_esmobc.yaml", edit=edit)).controller)
    out = st.step(Measurement(k=0, t=0.0, angle=0.05, p1=4.0e6, p2=3.0e6))
    c = out.command
    assert c.virtual_names[-1] == "dead_band_hat" and c.virtual[-1] == 20.0
    assert c.u == pytest.approx(smooth_inverse(st.u_prev, 20.0, 1.0)) and c.u != st.u_prev
    assert math.isfinite(c.u)
    assert yaml.safe_dump({"u": c.u})


def test_the_flow_estimate_is_stable_for_a_time_constant_below_half_a_sample():
    """Issue 31: the estimate's filter was an explicit Euler step, b += dt/tc (short - b), which
    diverges for tc < dt/2 (here dt/tc = 10: each step overshoots 9x).  The exact step of the
    first-order filter lands on the shortfall and stays there."""
    import math

    est = FlowDeadBand(None, 0.0, 1e-4, 1e9, 1.0)        # the model is only read by delivered()
    est.delivered = lambda *a: 100.0                    # the drive delivers 100 rad/s of 130 asked for
    for _ in range(50):
        b = est.step(0.0, 1e6, 1e6, 130.0, 1e-3)
    assert math.isfinite(b) and b == pytest.approx(30.0, rel=1e-6)


def test_the_true_d2_holds_the_drives_dead_band_share(tmp_path):
    """Issue 31: truth() took the plant's derivative with the command while the plant integrated the
    dead-zoned input, so the published true d2 left the dead band out.  A command inside the dead band
    moves nothing: the true d2 then cancels the nominal input term g(u) u (the observers' model thinks the
    command acts), and differs from the same plant's without a dead band by exactly that term."""
    sim, scn = _plant(tmp_path, 31.4)
    ref, _ = _plant(tmp_path, 0.0)
    for _ in range(50):
        sim.advance(0.0)
        ref.advance(0.0)
    sim.advance(25.0)                                   # inside the dead band: the drive delivers nothing
    ref.advance(0.0)
    assert sim.x == pytest.approx(ref.x, rel=1e-12)     # the same state: nothing was delivered
    t_db, t_ref = sim.truth(), ref.truth()
    nom = scn.plant.nominal.model
    share = nom.g_in(t_db.x1, t_db.x3, 25.0) * 25.0      # what the nominal model says the command does
    assert share != 0.0
    assert t_db.d2 == pytest.approx(t_ref.d2 - share, rel=1e-9, abs=1e-9 * abs(share))
