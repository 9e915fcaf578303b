# Ch. 7.3.2 case1: VF-PID (7.47); trajectory ch7_case1, load 10 kg on the drum.
# Thesis Table 7-2 (slow, 10 kg): M_e 1.0033, sigma_e 0.1329 deg (rig experiments: the targets are orderings and magnitudes).
# Plant and nominal model: the DERIVED bench set eha_bench_derived (Table 6-1 with D_P x10; Table 6-1 as printed
# needs 18,000-29,000 rpm: docs/eha_parameters.md); param_set: table_6_1 selects the thesis set.
# The true plant adds the load's inertia m r^2 and its gravity torque, which the nominal model lacks.
/**:
  ros__parameters:
    run: {name: ch7_case1_vfpid, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_bench_derived
      substeps: 8       # ./ehs convergence: 8 -> 16 changes M_e by < 5 % (docs/convergence.md)
      initial_angle: 0.08726646259971647
      params: {m_load: 10.0}
ehs_controller:
  ros__parameters:
    trajectory: {type: ch7_case1}
    controller:
      type: pidvff
      params: {kp: 3.5e4, ki: 3.5e3, kd: 5.0e2, kv: 2.0e3}
    observer:
      type: none
      params: {}
