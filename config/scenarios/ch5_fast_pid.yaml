# Ch. 5 slow-motion trajectory (5.54) under disturbances (5.49), PID baseline of
# Ch. 5.4.1 item 4 (K_P = 750, K_I = 500, K_D = 0.02).  Thesis text (Table 5-4 repeats 5-3): M_e = 0.5364 deg.
# True plant: Table 5-1 (with friction); nominal model: Table 5-2.
# Run length and steady-state window are not stated in the thesis (interpretation S-1).
/**:
  ros__parameters:
    run:
      name: ch5_fast_pid
      dt: 0.001
      duration: 20.0
      mode: lockstep
      window_t0: 10.0
      window_t1: 20.0
    model:
      type: valve
      param_set: table_5_2
ehs_plant:
  ros__parameters:
    plant:
      param_set: table_5_1
      substeps: 4           # converged: halving the step changes M_e by < 1e-5 (docs/convergence.md)
      initial_angle: 0.0
    disturbance:            # (5.49)
      d1: {amplitude: 1500.0, omega: 3.141592653589793}
      d2: {amplitude: 1.0e6, omega: 3.141592653589793}
ehs_controller:
  ros__parameters:
    trajectory:
      type: ch5_fast        # (5.54)
    controller:
      type: pid
      params: {kp: 750.0, ki: 500.0, kd: 0.02}
    guard:
      use_pressures: false
