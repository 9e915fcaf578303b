# Issue 20: tune DESO-OFRC (Ch. 7.2, (7.26)-(7.42)) for the pump bench at 1 kHz, robustly: the gains are judged
# by their WORST M_e over a set of plants - the nominal one (eha_bench_derived, 10 kg) and 7 draws within the
# uncertainty a lab has about its rig (the load +-50 %, friction, inertia, bulk modulus and leakage +-20 %);
# the nominal model of the observers stays eha_bench_derived.  Ch. 7.3.2 case 1 (Table 7-2), 40 s, window 20-40 s,
# sampled at 1 kHz with the bench's encoder (20,000 counts/rev) and transmitters: what the bench computes.
# Trial 0 = the thesis's gains (the baseline to beat).  The pump's speed command may not chatter more than
# 3x the thesis gains' (u_tv, total variation of the command per second; theirs ~1,060 rad/s per s): tuned on
# M_e alone, the gains raise the observer bandwidth until the command moves 24,000 rad/s per s (docs/tuning.md).
# The result is an overlay labelled TUNED (config/overlays/ch7_case1_deso_ofrc_tuned.yaml), NOT the thesis's
# gains; docs/tuning.md has the numbers.
study:
  name: ch7_deso_ofrc_tune
  title: "Ch. 7 case 1 DESO-OFRC at 1 kHz: gains tuned for the worst M_e over 8 bench plants"
  cases:
    - {label: DESO-OFRC, scenario: scenarios/tune_ch7_case1_deso_ofrc.yaml}
  mode: monte_carlo
  samples: 7
  seed: 7
  vary:
    plant.params.m_load: {uniform: [-0.5, 0.5], relative: true}
    plant.params.J_A: {uniform: [-0.2, 0.2], relative: true}
    plant.params.B: {uniform: [-0.2, 0.2], relative: true}
    plant.params.A_f: {uniform: [-0.2, 0.2], relative: true}
    plant.params.beta_e: {uniform: [-0.2, 0.2], relative: true}
    plant.params.C_t: {uniform: [-0.2, 0.2], relative: true}
  tune:
    trials: 60
    seed: 1
    sampler: tpe
    startup: 12
    prune_every: 4
    params:                                   # the thesis's (Ch. 7.3.1) values in the middle of each range
      controller.params.k1: {low: 10.0, high: 640.0, log: true}
      controller.params.k2: {low: 2.0, high: 120.0, log: true}
      controller.params.k3: {low: 4.0, high: 240.0, log: true}
      controller.params.tau1: {low: 0.001, high: 0.05, log: true}
      controller.params.tau2: {low: 0.001, high: 0.05, log: true}
      observer.params.omega1: {low: 10.0, high: 400.0, log: true}
      observer.params.omega2: {low: 10.0, high: 400.0, log: true}
    objectives:
      - {metric: M_e, over: max}
    constraints:
      - {metric: saturated_pct, over: max, le: 5.0}     # the pump's speed limit hit at most 5 % of the time
      - {metric: u_tv, over: max, le: 3200.0}           # chattering: at most ~3x the thesis gains'
