# Issue 19: identification experiment on the EHA - slow triangles (30-40 deg) at six speeds from 0.5 to 30 deg/s, no excitation: the friction curve B phi' + A_f S_f(phi') speed by speed and the load's gravity torque (up vs down).
# Closed loop around a SAFE, LOW-GAIN PID (K_P 1000, K_I 300: a third of Ch. 6's 2250 / 125 in K_P) that keeps the actuator
# inside 10-60 deg and the chambers inside (0, 10) MPa; the excitation is added to its command (ehs_core.excitation).
# The simulated plant: the TEST set eha_ident_truth (non-nominal), a drive dead band of 10 % of full speed (31.4 of
# 314 rad/s), the encoder's 20,000 counts/rev and the transmitters' noise (25 kPa rms, 12-bit ADC), a 1 kg load on the
# drum.  The circuit is precharged to 4.5 MPa (the check valves stay shut; docs/identification.md).  On a rig: the same
# controller and excitation with plant:=hw (docs/identification.md, "Recording on a bench").
/**:
  ros__parameters:
    run: {name: ident_eha_ramps, dt: 0.001, duration: 72.0, mode: lockstep}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_ident_truth
      substeps: 8
      initial_angle: 0.5235987755982988      # 30 deg: where the ramps start
      initial_p_mean: 4.5e6
      dead_band: 31.4
      params: {m_load: 1.0}
    sensors:
      seed: 8
      encoder: {enabled: true}
      pressure: {enabled: true, noise_std: 25000.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ramps, amplitude: 5.0, offset: 35.0, speed_min: 0.5, speed_max: 30.0, n_speeds: 6}
    controller:
      type: pid
      params: {kp: 1000.0, ki: 300.0, kd: 0.0}
    guard: {angle_min: 0.0873, angle_max: 1.2217}    # 5..70 deg: a bench's soft limits
