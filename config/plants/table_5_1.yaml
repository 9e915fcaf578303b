# Valve-controlled EHSS with friction, Table 5-1: the TRUE plant of the Ch. 5 simulations.
# D_m is blank in the thesis table; Table 3-1's value is used (interpretation V-1).
# c_f (slope of the tanh friction sign) is not given; 1/omega_s is used (V-3).
model: valve
source: "Thesis Table 5-1 (D_m from Table 3-1; c_f = 1/omega_s)"
params:
  J: 0.2
  B: 90.0
  D_m: 5.8e-5
  beta_e: 7.0e8
  C_t: 1.0e-12      # C_1 in Table 5-1
  C_0: 0.0          # m^3/(s Pa^2)
  C_2: 1.0e-12      # m^3/s
  k_t: 1.1969e-8
  P_s: 1.0e7
  V_t: 1.16e-4
  tau_c: 35.0       # tau_c0, N m
  tau_s: 40.0       # tau_s0, N m
  omega_s: 0.01     # rad/s
  c_f: 100.0        # s/rad (not in the thesis)
