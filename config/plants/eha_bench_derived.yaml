# DERIVED, NOT IDENTIFIED: Table 6-1 with the pump displacement x10 (D_P = 1.544e-7 m^3/rad,
# ~0.97 cm^3/rev, the size of a compact power unit's gear pump). With Table 6-1 as printed the
# Ch. 6-7 experiments need 18,000-29,000 rpm from the pump (./ehs feasibility); with this set
# 1,840-2,900 rpm. Evidence and alternatives: docs/eha_parameters.md. Replace by the rig's
# identified values.
model: eha
source: "Table 6-1 with D_P x10 (derived by ./ehs feasibility; docs/eha_parameters.md)"
params:
  B: 50.0
  A_f: 45.0
  J_A: 0.15
  D_A: 5.8442e-6
  D_P: 1.544e-7
  beta_e: 1.5e9
  C_t: 4.267e-12
  V01: 1.25e-5
  V02: 2.27e-5
  tau1: 100.0
  tau2: 5.0
