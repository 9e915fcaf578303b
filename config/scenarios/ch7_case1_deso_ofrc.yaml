# Ch. 7.3.2 case1: DESO-OFRC (7.26)-(7.42) on the ESO (7.2) + mismatched DOB (7.17); trajectory ch7_case1, load 10 kg on the drum.
# Thesis Table 7-2 (slow, 10 kg): M_e 0.8354, sigma_e 0.0960 deg (rig experiments: the targets are orderings and magnitudes).
# Plant and nominal model: the DERIVED bench set eha_bench_derived (Table 6-1 with D_P x10; Table 6-1 as printed
# needs 18,000-29,000 rpm: docs/eha_parameters.md); param_set: table_6_1 selects the thesis set.
# The true plant adds the load's inertia m r^2 and its gravity torque, which the nominal model lacks.
/**:
  ros__parameters:
    run: {name: ch7_case1_deso_ofrc, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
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
      type: dsc
      params: {k1: 80.0, k2: 15.0, k3: 30.0, tau1: 0.01, tau2: 0.01}
    observer:
      type: eso_dob
      params: {omega1: 50.0, omega2: 50.0, use_dob: true}
