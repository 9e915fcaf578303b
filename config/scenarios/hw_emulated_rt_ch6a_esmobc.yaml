# Ch. 6.3.2 a) ESMOBC in the COMPOSED REAL-TIME LOOP through the hardware path, with the bench
# emulator playing the rig: rt_loop (bridge + ESMO + DSC in one process and one loop thread) ->
# CAN (python-can virtual bus: MotorCommand frames, MD03 speed register) -> emulator thread (EHA
# plant, 5000-ppr x4 encoder counts, 4-20 mA currents, 1 kHz on the wall clock) -> CAN -> rt_loop.
# The board's samples clock the loop (docs/realtime.md); the bridge's 20-ms watchdogs are on.
#   ros2 run ehs_bringup rt_loop --ros-args --params-file THIS [-p ehs_rt:seconds:=60]
#   ./ehs bench measures it beside the sim-plant loop.
# On the rig use bench_ch6a_esmobc.yaml instead (SocketCAN can0, no emulator).
/**:
  ros__parameters:
    run: {name: hw_emulated_rt_ch6a_esmobc, dt: 0.001, duration: 40.0, mode: realtime, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_bench_derived
      substeps: 8       # ./ehs convergence: 8 -> 16 changes M_e by < 5 % (docs/convergence.md)
      initial_angle: 0.08726646259971647
      params: {m_load: 1.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch6_slow}
    controller:
      type: dsc
      params: {k1: 80.0, k2: 505.0, k3: 30.0, tau1: 0.01, tau2: 0.01}
    observer:
      type: esmo
      params: {omega: 120.0}
ehs_bridge:
  ros__parameters:
    can: {interface: virtual, channel: ehs_bench_rt}
    emulator: {enabled: true, scenario: scenarios/hw_emulated_rt_ch6a_esmobc.yaml}
    safety: {command_timeout: 0.02, sensor_timeout: 0.02, angle_min: -0.2, angle_max: 1.6, pressure_max: 1.2e7}
ehs_rt:
  ros__parameters:
    source: bridge
