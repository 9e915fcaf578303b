# Ch. 4.3.1: the dual ESMO (4.3)-(4.4) in open loop, u = 5 sin(2 pi t) V, with
# d1 = 1500 sin(2 pi t) rad/s^2 and d2 = 1e6 sin(2 pi t) rad/s^3, observer bandwidth 400.
# Thesis (Fig. 4-2): max |x2 error| 0.0573 / 0.0657 / 0.0778 rad/s and max |d1 error|
# 62.8146 / 73.5998 / 88.4152 rad/s^2 for omega = 450 / 400 / 350.
/**:
  ros__parameters:
    run: {name: ch4_openloop_w400, dt: 0.001, duration: 5.0, mode: lockstep, window_t0: 0.0}
    model: {type: valve, param_set: table_3_1}
ehs_plant:
  ros__parameters:
    plant: {param_set: table_3_1, substeps: 1}
    disturbance:
      d1: {amplitude: 1500.0, omega: 6.283185307179586}
      d2: {amplitude: 1.0e6, omega: 6.283185307179586}
ehs_controller:
  ros__parameters:
    trajectory: {type: constant}
    controller:
      type: openloop
      params: {amplitude: 5.0, omega: 6.283185307179586}
    observer:
      type: desmo
      params: {omega1: 400.0, omega2: 400.0, eta1: 1.0, eta2: 2.0e4, eps1: 1.0e-3, eps2: 10.0}
    guard: {use_pressures: true}
