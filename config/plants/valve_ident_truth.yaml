# A TEST PLANT for ./ehs identify --model valve (issue 19; docs/identification.md): Table 5-1 (the Ch. 5 true plant,
# with friction and leakage) moved off its values by -17 % to +50 %, so that an identification that returns its
# starting point (Table 5-1) fails.  Not from the thesis: the identification experiments
# (config/experiments/ident_valve.yaml) simulate it and identify it back.
model: valve
source: "Table 5-1 with J +20 %, B -17 %, beta_e +20 %, C_t +50 %, k_t -8 %, tau_c -14 %, tau_s +12 %"
params:
  J: 0.24
  B: 75.0
  D_m: 5.8e-5
  beta_e: 8.4e8
  C_t: 1.5e-12
  C_0: 0.0
  C_2: 1.0e-12
  k_t: 1.1e-8
  P_s: 1.0e7
  V_t: 1.16e-4
  tau_c: 30.0
  tau_s: 45.0
  omega_s: 0.01
  c_f: 100.0
