# Issue 20: tune ESMOBC (Ch. 6.2: the ESMO (6.5)-(6.12) + DSC (6.13)-(6.25)) for the pump bench at 1 kHz as a
# trade-off: the worst M_e over a set of plants against the mean chattering of the pump's speed command (u_tv,
# total variation per second), a Pareto front by NSGA-II.  The set: the nominal plant (eha_bench_derived, 1 kg)
# and 7 draws within what a lab is unsure of (the load +-50 %, friction, inertia, bulk modulus, leakage +-20 %);
# the observer's nominal model stays eha_bench_derived.  Ch. 6.3.2 a) (slow), 40 s, window 20-40 s, sampled at
# 1 kHz with the bench's encoder and transmitters.  Trial 0 = the thesis's gains.  The overlay written is the
# front's member with the lowest worst-M_e whose chattering stays within 3x the thesis gains' (a constraint).
# NOT in the thesis; the result is labelled TUNED (docs/tuning.md).
study:
  name: ch6a_esmobc_tune
  title: "Ch. 6 a) ESMOBC at 1 kHz: worst M_e over 8 bench plants vs chattering (Pareto)"
  cases:
    - {label: ESMOBC, scenario: scenarios/tune_ch6a_esmobc.yaml}
  mode: monte_carlo
  samples: 7
  seed: 6
  vary:
    plant.params.m_load: {uniform: [-0.5, 0.5], relative: true}
    plant.params.J_A: {uniform: [-0.2, 0.2], relative: true}
    plant.params.B: {uniform: [-0.2, 0.2], relative: true}
    plant.params.A_f: {uniform: [-0.2, 0.2], relative: true}
    plant.params.beta_e: {uniform: [-0.2, 0.2], relative: true}
    plant.params.C_t: {uniform: [-0.2, 0.2], relative: true}
  tune:
    trials: 60
    seed: 2
    sampler: nsga2
    prune_every: 4
    params:                                   # the thesis's (Ch. 6.3.1) values inside each range
      controller.params.k1: {low: 10.0, high: 640.0, log: true}
      controller.params.k2: {low: 60.0, high: 4000.0, log: true}
      controller.params.k3: {low: 4.0, high: 240.0, log: true}
      controller.params.tau1: {low: 0.001, high: 0.05, log: true}
      controller.params.tau2: {low: 0.001, high: 0.05, log: true}
      observer.params.omega: {low: 15.0, high: 1000.0, log: true}
    objectives:
      - {metric: M_e, over: max}
      - {metric: u_tv, over: mean}
    constraints:
      - {metric: saturated_pct, over: max, le: 5.0}
      - {metric: u_tv, over: max, le: 17000.0}          # ~3x the thesis gains' (5,600 rad/s per s)
