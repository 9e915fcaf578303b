# Issue 19: identification experiment on the EHA - a chirp on the pump command (50 rad/s, 0.5 -> 40 Hz in 20 s) over a slow sine: the VALIDATION record (a signal the fit did not see).
# Closed loop around a SAFE, LOW-GAIN PID (K_P 1000, K_I 300: a third of Ch. 6's 2250 / 125 in K_P) that keeps the actuator
# inside 10-60 deg and the chambers inside (0, 10) MPa; the excitation is added to its command (ehs_core.excitation).
# The simulated plant: the TEST set eha_ident_truth (non-nominal), a drive dead band of 10 % of full speed (31.4 of
# 314 rad/s), the encoder's 20,000 counts/rev and the transmitters' noise (25 kPa rms, 12-bit ADC), a 1 kg load on the
# drum.  The circuit is precharged to 4.5 MPa (the check valves stay shut; docs/identification.md).  On a rig: the same
# controller and excitation with plant:=hw (docs/identification.md, "Recording on a bench").
/**:
  ros__parameters:
    run: {name: ident_eha_chirp, dt: 0.001, duration: 25.0, mode: lockstep}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_ident_truth
      substeps: 8
      initial_angle: 0.6108652381980153      # 35 deg
      initial_p_mean: 4.5e6
      dead_band: 31.4
      params: {m_load: 1.0}
    sensors:
      seed: 8
      encoder: {enabled: true}
      pressure: {enabled: true, noise_std: 25000.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: sine, amplitude: 20.0, omega: 0.5235987755982988, offset: 35.0}
    controller:
      type: pid
      params: {kp: 1000.0, ki: 300.0, kd: 0.0}
    guard: {angle_min: 0.0873, angle_max: 1.2217}    # 5..70 deg: a bench's soft limits
    excitation: {type: chirp, amplitude: 50.0, f_lo: 0.5, f_hi: 40.0, period: 20.0, t_start: 2.0}
