# TUNED gains - NOT the thesis's: ./ehs tune config/studies/ch6a_esmobc_tune.yaml, trial 42 of study 'ch6a_esmobc_tune'
# (runs/tune_ch6a_esmobc_tune/study.db), started 2026-12-18 at commit ed2621136595e9e884297a3926ac29a956a1a4db.
# An overlay of tune_ch6a_esmobc.yaml: apply it on top (./ehs experiment 'overlay:', or
#   ros2 run ... --params-file SCENARIO --params-file THIS).
# The set: 8 plants (the nominal + 7 draws of plant.params.m_load, plant.params.J_A, plant.params.B, plant.params.A_f, plant.params.beta_e, plant.params.C_t, seed 6).
# Objectives and constraints over the set, tuned (thesis gains):
#   max(M_e) = 0.29084 (0.513755)
#   mean(u_tv) = 12895.7 (5888.47)
#   max(saturated_pct) = 0.164996 (0), required <= 5
#   max(u_tv) = 15181 (6839.53), required <= 17000
# On the nominal plant: M_e 0.207664 deg (thesis gains 0.336232), digest a836a4be61e8db37.
# The thesis's gains: k1 80, k2 505, k3 30, tau1 0.01, tau2 0.01, omega 120
/**:
  ros__parameters:
    run:
      name: tune_ch6a_esmobc_tuned
ehs_controller:
  ros__parameters:
    controller:
      params:
        k1: 322.01430897101267
        k2: 93.17293605879972
        k3: 84.36132551558876
        tau1: 0.004097133426491916
        tau2: 0.004078104363278999
    observer:
      params:
        omega: 193.76996766194324
