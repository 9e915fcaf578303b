# Pump-controlled EHA (VSPHS), nominal parameters identified on the rig: Table 6-1 (= Table 7-1).
# The bench-side values below the table (drum, valves, motor) are not in the thesis:
# see docs/interpretations.md E-3 ... E-5.
model: eha
source: "Thesis Table 6-1 / Table 7-1; S_f slopes of Ch. 6.3.1"
params:
  B: 50.0             # N m s/rad
  A_f: 45.0           # N m
  J_A: 0.15           # kg m^2
  D_A: 5.8442e-6      # m^3/rad
  D_P: 0.1544e-7      # m^3/rad
  beta_e: 1.5e9       # Pa
  C_t: 4.267e-12      # m^3/(s Pa)
  V01: 1.25e-5        # m^3
  V02: 2.27e-5        # m^3
  tau1: 100.0
  tau2: 5.0
