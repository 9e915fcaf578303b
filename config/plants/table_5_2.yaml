# Nominal valve-EHSS parameters of Table 5-2: the model that ESO-BC (5.47) is designed on.
# Values that Table 5-2 does not list (J, D_m, P_s, friction) are those of Table 5-1.
model: valve
source: "Thesis Table 5-2 (others from Table 5-1)"
params:
  J: 0.2
  B: 80.0           # B_0
  D_m: 5.8e-5
  beta_e: 7.0e8     # beta_e0
  C_t: 1.0e-12      # C_10
  C_0: 0.0          # C_00
  C_2: 0.0          # C_20
  k_t: 1.0e-8       # k_t0
  P_s: 1.0e7
  V_t: 1.0e-4       # V_t0
  tau_c: 35.0
  tau_s: 40.0
  omega_s: 0.01
  c_f: 100.0
