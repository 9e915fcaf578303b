# Ch. 5 slow trajectory (5.53) under (5.49): ESO-BC (5.47)-(5.48), the model-based baseline.
# k1 = 450, k2 = 350, k3 = 350; omega1 = omega2 = 1000; designed on Table 5-2, plant Table 5-1.
# Thesis Table 5-3 (slow): M_e 0.0315, mu_e 0.0151, sigma_e 0.0104 deg.
/**:
  ros__parameters:
    run: {name: ch5_slow_esobc, dt: 0.001, duration: 20.0, mode: lockstep, window_t0: 10.0, window_t1: 20.0}
    model: {type: valve, param_set: table_5_2}
ehs_plant:
  ros__parameters:
    plant: {param_set: table_5_1, substeps: 4}
    disturbance:
      d1: {amplitude: 1500.0, omega: 3.141592653589793}
      d2: {amplitude: 1.0e6, omega: 3.141592653589793}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch5_slow}
    controller:
      type: backstepping
      params: {k1: 450.0, k2: 350.0, k3: 350.0}
    observer:
      type: deso
      params: {omega1: 1000.0, omega2: 1000.0}
