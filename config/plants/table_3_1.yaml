# Valve-controlled EHSS, Table 3-1 (identical to Table 4-1). Used as true and nominal
# parameters in Ch. 3 and Ch. 4.
model: valve
source: "Thesis Table 3-1 / Table 4-1 (system of [76])"
params:
  J: 0.2            # kg m^2
  B: 90.0           # N m s/rad
  D_m: 5.8e-5       # m^3/rad
  beta_e: 7.0e8     # Pa
  C_t: 1.0e-12      # m^3/(s Pa)
  k_t: 1.1969e-8    # m^3/(s V Pa^0.5)
  P_s: 1.0e7        # Pa
  V_t: 1.16e-4      # m^3
