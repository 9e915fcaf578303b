# A TEST PLANT for ./ehs identify (issue 19; docs/identification.md): the bench set eha_bench_derived
# moved off its values by -20 % to +20 %, so that an identification that only returns its starting
# point (the nominal set) fails.  Not a rig: the identification experiments (config/experiments/
# ident_eha*.yaml) simulate this plant with the encoder's quantisation and the transmitters' noise
# and a drive dead band of 10 % of full speed, and identify it back.
model: eha
source: "eha_bench_derived with J_A +20 %, B -20 %, A_f -16 %, D_P +5 %, beta_e -20 %, C_t +15 %, tau1/tau2 -20 %"
params:
  B: 40.0
  A_f: 38.0
  J_A: 0.18
  D_A: 5.8442e-6
  D_P: 1.62e-7
  beta_e: 1.2e9
  C_t: 4.9e-12
  V01: 1.25e-5
  V02: 2.27e-5
  tau1: 80.0
  tau2: 4.0
