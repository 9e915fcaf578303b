# Ch. 5 fast trajectory (5.54) under (5.49): NN-DOB sliding mode controller (5.31) with the NN-DOBs (5.25), the proposed method.
# lambda = 1000, k = 150, eta1 = 1000.0, eta2 = 4.1e4; varsigma = (100, 50, 100, 100); xi = (350, 1.5e4, 1.5e4);
# 51-node RBF networks with the learning rates and leakages of Ch. 5.4.1; kappa1 = kappa2 = 0.005.
# Centres, widths, input scales and the initial g2 weights are not in the thesis: N-1, N-4.
# Thesis text (fast): no number is given for the proposed method. 
# The reaching rate eta2 = 4.1e4 1/s needs h <= 20 us (50 RK4 steps per 1 ms sample): docs/convergence.md.
# Sampled at 1 kHz (the ROS graph) the same gains saturate the valve: docs/reproduction.md.
/**:
  ros__parameters:
    run: {name: ch5_fast_nnsmc, dt: 0.001, duration: 20.0, mode: lockstep, window_t0: 10.0, window_t1: 20.0}
    model: {type: valve, param_set: table_5_2}
ehs_plant:
  ros__parameters:
    plant: {param_set: table_5_1, substeps: 50}   # continuous semantics: h = 20 us (docs/convergence.md)
    disturbance:
      d1: {amplitude: 1500.0, omega: 3.141592653589793}
      d2: {amplitude: 1.0e6, omega: 3.141592653589793}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch5_fast}
    controller:
      type: nn_smc
      params: {lam: 1000.0, k: 150.0, eta1: 1000.0, eta2: 4.1e4}
    observer:
      type: nndob
      params:
        use_dob: true
        levant_x1: [100.0, 50.0, 100.0, 100.0]
        levant_x3: [350.0, 1.5e4, 1.5e4]
        kappa1: 0.005
        kappa2: 0.005
