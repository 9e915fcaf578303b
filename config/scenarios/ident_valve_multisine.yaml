# Issue 19: identification experiment on the valve system (2.1)-(2.6) - a multisine on the valve voltage (1.5 V peak, 40 tones 1-150 Hz, Schroeder phases) over a slow sine: inertia, bulk modulus, flow gain.
# Closed loop around a SAFE, LOW-GAIN PID (K_P 100 V/rad, K_I 50: Ch. 5's PID has K_P 750); the excitation is added to
# its command (ehs_core.excitation).  The simulated plant: the TEST set valve_ident_truth (non-nominal), the encoder's
# 20,000 counts/rev and the transmitters' noise (25 kPa rms, 12-bit ADC).  docs/identification.md.
/**:
  ros__parameters:
    run: {name: ident_valve_multisine, dt: 0.001, duration: 20.0, mode: lockstep}
    model: {type: valve, param_set: table_5_1}
ehs_plant:
  ros__parameters:
    plant:
      param_set: valve_ident_truth
      substeps: 20      # RK4 stable on the friction tanh: (tau_c + tau_s) c_f / J = 3e4 1/s needs h < 9e-5 s
      initial_angle: 0.0
    sensors:
      seed: 20
      encoder: {enabled: true}
      pressure: {enabled: true, noise_std: 25000.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: sine, amplitude: 15.0, omega: 1.2566370614359172, offset: 0.0}
    controller:
      type: pid
      params: {kp: 100.0, ki: 50.0, kd: 0.0}
    guard: {angle_min: -1.0, angle_max: 1.0, use_pressures: false}
    excitation: {type: multisine, amplitude: 1.5, f_lo: 1.0, f_hi: 150.0, n_tones: 40, period: 10.0, t_start: 1.0}
