# Backstepping on the SVF differentiator of the example plug-in (observer.type: svf), no
# disturbance observer: the Ch. 4 slow trajectory and disturbances (4.39) of
# config/scenarios/ch4_slow_desmo_bc.yaml, the same gains k1 = 450, k2 = 350, k3 = 100.
# With the plug-in installed (pip install -e examples/ehs_plugin_example):
#   ./ehs batch examples/ehs_plugin_example/scenarios/ch4_slow_bc_svf.yaml
#   ros2 run ehs_controllers controller_node --ros-args --params-file THIS   (+ plant_node)
/**:
  ros__parameters:
    run: {name: ch4_slow_bc_svf, dt: 0.001, duration: 20.0, mode: lockstep, window_t0: 10.0, window_t1: 20.0}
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
      type: svf
      params: {omega: 300.0, zeta: 1.0}
    guard: {use_pressures: true}
