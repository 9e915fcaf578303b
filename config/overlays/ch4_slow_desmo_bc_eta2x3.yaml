# TUNED gains - NOT the thesis's: chosen by analysis (docs/tuning.md, "Why DESMO-BC loses the loop"), checked by
# ./ehs sweep config/studies/ch4_desmo_eta.yaml.
# An overlay of ch4_slow_desmo_bc.yaml: apply it on top (./ehs experiment 'overlay:', a study case's 'overlay:', or
#   ros2 run ... --params-file SCENARIO --params-file THIS).
# The pressure ESMO's switching gain eta2 x3 (2e4 -> 6e4 rad/s^3) with its boundary layer eps2 x3 (10 -> 30 rad/s^2):
# the in-layer gain eta2/eps2 (2e3 1/s, RK4's stability at 1 ms) unchanged, the slope bound 2 omega2 eta2 of the
# disturbance estimate (4.4) x3.  Nominal plant: M_e 0.0926 -> 0.0922 deg.
/**:
  ros__parameters:
    run:
      name: ch4_slow_desmo_bc_eta2x3_tuned
ehs_controller:
  ros__parameters:
    observer:
      params: {eta2: 6.0e+4, eps2: 30.0}
