# TUNED gains - NOT the thesis's: ./ehs tune config/studies/ch7_deso_ofrc_tune.yaml, trial 22 of study 'ch7_deso_ofrc_tune'
# (runs/tune_ch7_deso_ofrc_tune/study.db), started 2026-12-18 at commit 07777b55235c7f9f66b6997a024b7b4f0d868c1e.
# An overlay of tune_ch7_case1_deso_ofrc.yaml: apply it on top (./ehs experiment 'overlay:', or
#   ros2 run ... --params-file SCENARIO --params-file THIS).
# The set: 8 plants (the nominal + 7 draws of plant.params.m_load, plant.params.J_A, plant.params.B, plant.params.A_f, plant.params.beta_e, plant.params.C_t, seed 7).
# Objectives and constraints over the set, tuned (thesis gains):
#   max(M_e) = 0.441462 (3.52085)
#   max(saturated_pct) = 0 (0), required <= 5
#   max(u_tv) = 3036.93 (1353.43), required <= 3200
# On the nominal plant: M_e 0.336869 deg (thesis gains 0.875887), digest c410767901f82779.
# The thesis's gains: k1 80, k2 15, k3 30, tau1 0.01, tau2 0.01, omega1 50, omega2 50
/**:
  ros__parameters:
    run:
      name: tune_ch7_case1_deso_ofrc_tuned
ehs_controller:
  ros__parameters:
    controller:
      params:
        k1: 246.57314608465776
        k2: 7.964889436077571
        k3: 102.69771968354615
        tau1: 0.005112152921792513
        tau2: 0.007500047177972755
    observer:
      params:
        omega1: 11.189946326263428
        omega2: 72.93448705205876
