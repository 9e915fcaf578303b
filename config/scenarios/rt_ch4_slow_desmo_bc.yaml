# REAL-TIME variant of ch4_slow_desmo_bc.yaml: the same DESMO-BC run with the plant and the controller as
# separate processes at 1 kHz on the wall clock (the plant node holds the last command; a command that is
# not in by the next tick is counted late). Metrics differ from lockstep by the loop's timing.
#   ros2 launch ehs_bringup lockstep.launch.py params_file:=THIS [record:=ros2bag]
#   (or any scenario with mode:=realtime; as a bench PC places the processes: docs/realtime.md)
# DESMO-BC (proposed), slow trajectory. Thesis Table 4-2: M_e 0.0864, mu_e 0.0578, sigma_e 0.0255 deg.
# Ch. 4.3.2: k1 = 450, k2 = 350, k3 = 100; disturbances (4.39); initial angle 5 deg.
# Run length and steady-state window are not stated (interpretation S-1).
/**:
  ros__parameters:
    run: {name: rt_ch4_slow_desmo_bc, dt: 0.001, duration: 20.0, mode: realtime, window_t0: 10.0, window_t1: 20.0}
    model: {type: valve, param_set: table_3_1}
ehs_plant:
  ros__parameters:
    plant: {param_set: table_3_1, substeps: 1, initial_angle: 0.08726646259971647}
    disturbance:
      d1: {amplitude: 1500.0, omega: 6.283185307179586, phase: 0.2617993877991494}
      d2: {amplitude: 1.0e6, omega: 6.283185307179586, phase: 0.19634954084936207}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch4_slow}
    controller:
      type: backstepping
      params: {k1: 450.0, k2: 350.0, k3: 100.0, x3_source: measured}
    observer:
      type: desmo
      params: {omega1: 450.0, omega2: 450.0, eta1: 1.0, eta2: 2.0e4, eps1: 1.0e-3, eps2: 10.0}
    guard: {use_pressures: true}
