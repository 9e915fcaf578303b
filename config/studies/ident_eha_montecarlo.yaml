# Issue 30: the Monte-Carlo acceptance study of ./ehs identify (docs/identification.md, "Acceptance study").
# 12 TEST plants drawn around the bench set eha_bench_derived independently of the fit's prior: every parameter the
# fit estimates (J_A, B, A_f, D_P, beta_e, C_t, tau1, tau2) uniform within +-35 %, a drive lag of 0-30 ms, a dead band
# of 0-15 % of full speed and a load of 0-20 kg on the drum.  Each plant runs the shipped identification experiments
# (config/experiments/ident_eha.yaml: the same safe PID, excitation, encoder and transmitter models) and is identified
# with the one command line below; then ESMOBC (Ch. 6.3.2 a-c, the thesis's gains) runs on it with the identified and
# with the true nominal model.  Run:  ./ehs ident-study config/studies/ident_eha_montecarlo.yaml
ident_study:
  name: ident_eha_montecarlo
  title: "./ehs identify on 12 EHA test plants drawn far off the prior"
  plants: 12
  seed: 30
  base: eha_bench_derived
  spread: 0.35
  lag_max: 0.03
  dead_band_max: 0.15
  load_max: 20.0
  experiments:
    fit: [scenarios/ident_eha_multisine.yaml, scenarios/ident_eha_prbs.yaml, scenarios/ident_eha_ramps.yaml]
  identify: ["--motor-lag"]
  # issue 30's acceptance: J_total, B_f, A_f within 10 %; C_t, beta_e, the dead band and the lag within 15 %
  # (a truth near zero: the dead band to 0.5 % of full speed, the lag to one sample - the floors)
  tolerances: {J: 0.10, B: 0.10, A_f: 0.10, C_t: 0.15, beta_e: 0.15, dead_band: 0.15, motor_tc: 0.15}
  floors: {dead_band: 1.57, motor_tc: 0.001}
  esmobc: [scenarios/ch6a_esmobc.yaml, scenarios/ch6b_esmobc.yaml, scenarios/ch6c_esmobc.yaml]
  esmobc_tolerance: 0.10
