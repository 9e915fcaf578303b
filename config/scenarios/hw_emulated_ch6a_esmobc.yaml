# Ch. 6.3.2 a) ESMOBC through the HARDWARE PATH with the bench emulator ("hw-emulated"):
# controller -> ehs/command -> bridge_node -> CAN (python-can virtual bus, MotorCommand frames,
# MD03 speed register) -> emulator (EHA plant, 5000-ppr x4 encoder counts, 4-20 mA currents) -> CAN
# -> bridge_node -> ehs/sensor_state.  Lockstep over CAN (MotorCommand.Sequence = sample mod 256).
# Run:  ros2 run ehs_hw_bridge bridge_node --ros-args --params-file THIS
#       ros2 run ehs_controllers controller_node --ros-args --params-file THIS
/**:
  ros__parameters:
    run: {name: hw_emulated_ch6a_esmobc, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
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
    can: {interface: virtual, channel: ehs_bench}
    emulator: {enabled: true, scenario: scenarios/hw_emulated_ch6a_esmobc.yaml}
    # lockstep through the emulator: the loop waits for the controller, so the watchdogs get slack; no
    # re-arm ramp at the start: the run is compared with the sim plant's, which has none (docs/safety.md)
    safety: {command_timeout: 1.0, sensor_timeout: 2.0, angle_min: -0.2, angle_max: 1.6, pressure_max: 1.2e7,
             rearm_ramp: 0.0}
