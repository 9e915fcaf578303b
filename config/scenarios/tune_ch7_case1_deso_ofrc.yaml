# Ch. 7.3.2 case 1 DESO-OFRC (ch7_case1_deso_ofrc.yaml) with the bench's sensors: the 5000-ppr encoder read in
# quadrature (20,000 counts/rev) and the two transmitters' noise (25 kPa rms, 12-bit ADC).  What ./ehs tune
# (config/studies/ch7_deso_ofrc_tune.yaml) tunes on: gains tuned on ideal sensors buy their accuracy with an
# observer bandwidth that quantisation noise would turn into chattering on the bench.  Thesis gains (Ch. 7.3.1).
/**:
  ros__parameters:
    run: {name: tune_ch7_case1_deso_ofrc, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_bench_derived
      substeps: 8       # ./ehs convergence: 8 -> 16 changes M_e by < 5 % (docs/convergence.md)
      initial_angle: 0.08726646259971647
      params: {m_load: 10.0}
    sensors:
      seed: 71
      encoder: {enabled: true}
      pressure: {enabled: true, noise_std: 25000.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch7_case1}
    controller:
      type: dsc
      params: {k1: 80.0, k2: 15.0, k3: 30.0, tau1: 0.01, tau2: 0.01}
    observer:
      type: eso_dob
      params: {omega1: 50.0, omega2: 50.0, use_dob: true}
