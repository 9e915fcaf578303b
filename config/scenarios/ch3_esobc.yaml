# ESOBC: ESO (3.37) (position only) + backstepping. Thesis Table 3-2 M_e: 0.0045 / 0.0500 / 0.2860 deg; Table 3-5 matched error 8.5159e5.
# Ch. 3.3: trajectory (3.44); d1 (3.45) from 20 s, d2 (3.46) from 40 s; k1 = 450, k2 = 350, k3 = 100.
# Tables 3-2..3-4 report three steady-state phases; the windows used are the last 10 s of each
# phase ([10, 20], [30, 40], [50, 60] s; interpretation S-2). run.window_* holds the last one.
/**:
  ros__parameters:
    run: {name: ch3_esobc, dt: 0.001, duration: 60.0, mode: lockstep, window_t0: 50.0, window_t1: 60.0}
    model: {type: valve, param_set: table_3_1}
ehs_plant:
  ros__parameters:
    plant: {param_set: table_3_1, substeps: 1}
    disturbance:
      d1: {amplitude: 1500.0, omega: 3.141592653589793, t_start: 20.0}
      d2: {amplitude: 1.0e6, omega: 3.141592653589793, t_start: 40.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch3}
    controller:
      type: backstepping
      params: {k1: 450.0, k2: 350.0, k3: 100.0, x3_source: estimate}
    observer:
      type: eso
      params: {omega: 450.0}
    guard: {use_pressures: false}
