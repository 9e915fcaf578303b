# Issue 19: Ch. 6.3.2 a) ESMOBC on the TEST plant eha_ident_truth WITH its drive dead band (31.4 rad/s, 10 % of full
# speed), the identified model as nominal and the identified dead band compensated on the command (the smooth
# inverse, docs/deadzone.md): everything the controller knows of the bench comes from ./ehs identify.
/**:
  ros__parameters:
    run: {name: ident_ch6a_esmobc_identified_dz, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_identified}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_ident_truth
      dead_band: 31.4        # the drive's dead band: 10 % of full speed, as in the identification bags
      substeps: 8       # ./ehs convergence: 8 -> 16 changes M_e by < 5 % (docs/convergence.md)
      initial_angle: 0.08726646259971647
      params: {m_load: 1.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch6_slow}
    controller:
      type: dsc
      params: {k1: 80.0, k2: 505.0, k3: 30.0, tau1: 0.01, tau2: 0.01}
    output: {dead_zone: fixed, dead_band: 31.247}   # the identified dead band (eha_identified: identified.drive)
    observer:
      type: esmo
      params: {omega: 120.0}
