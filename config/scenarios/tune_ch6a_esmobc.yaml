# Ch. 6.3.2 a) ESMOBC (ch6a_esmobc.yaml, thesis gains of Ch. 6.3.1) with the bench's sensors: the 5000-ppr
# encoder in quadrature (20,000 counts/rev) and the two transmitters' noise (25 kPa rms, 12-bit ADC, NE 43
# saturation).  What ./ehs tune (config/studies/ch6a_esmobc_tune.yaml) tunes on (docs/tuning.md).
/**:
  ros__parameters:
    run: {name: tune_ch6a_esmobc, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_bench_derived
      substeps: 8       # ./ehs convergence: 8 -> 16 changes M_e by < 5 % (docs/convergence.md)
      initial_angle: 0.08726646259971647
      params: {m_load: 1.0}
    sensors:
      seed: 61
      encoder: {enabled: true}
      pressure: {enabled: true, noise_std: 25000.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch6_slow}
    controller:
      type: dsc
      params: {k1: 80.0, k2: 505.0, k3: 30.0, tau1: 0.01, tau2: 0.01}
    observer:
      type: esmo
      params: {omega: 120.0}
