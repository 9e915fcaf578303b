# Ch. 6.3.2 a) ESMOBC ON THE BENCH: bridge_node on SocketCAN can0, 1 kHz real time.
#   sudo ip link set can0 up type can bitrate 1000000
#   ros2 run ehs_hw_bridge bridge_node --ros-args --params-file THIS
#   ros2 run ehs_controllers controller_node --ros-args --params-file THIS
# Or composed in one process, the loop clocked by the board's samples (docs/realtime.md):
#   ros2 run ehs_bringup rt_loop --ros-args --params-file THIS -p ehs_rt:fifo_priority:=80 -p ehs_rt:cpu:=3
# (cpu_dma_latency below needs write access to /dev/cpu_dma_latency: root or a udev rule, docs/realtime.md)
# Calibrate md03/encoder/transmitter/safety for the rig before the first run (docs/can_protocol.md).
/**:
  ros__parameters:
    run: {name: bench_ch6a_esmobc, dt: 0.001, duration: 40.0, mode: realtime, window_t0: 20.0, window_t1: 40.0}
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
    can: {interface: socketcan, channel: can0, bitrate: 1000000}
    md03: {gain: 0.7739, dead_band: 0.5, offset: 0.0, acceleration: 0, direction: 1.0}
    encoder: {ppr: 5000, quadrature: 4, zero_offset: 0.0, direction: 1.0}
    transmitter: {range_min: 0.0, range_max: 2.5e7}
    safety: {command_timeout: 0.02, sensor_timeout: 0.02, angle_min: -0.2, angle_max: 1.6, pressure_max: 1.2e7}
    emulator: {enabled: false}
ehs_rt:
  ros__parameters:
    source: bridge      # rt_loop only; bridge_node and controller_node ignore this section
    cpu_dma_latency_us: 0   # CPUs never halt while the loop runs (docs/realtime.md); warns if not permitted
