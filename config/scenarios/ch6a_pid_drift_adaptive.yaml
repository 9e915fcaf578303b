# Issue 19: ch6a_pid.yaml with a dead zone in the simulated pump drive that drifts from 10 % of full
# speed (31.4 rad/s) to 20 % over the run (temperature, load: the MD03's speed-register offset grows),
# compensated by the adaptive dead-zone inverse (ehs_core.deadzone: the dead band estimated from the
# pump's delivered flow; docs/deadzone.md). NOT in the thesis: its Ch. 8 names the drive's time-varying
# dead zone as future work.
# Ch. 6.3.2 a) PID (Ch. 6.3.1 item 2); trajectory ch6_slow, load 1 kg on the drum.
# Thesis Table 6-2 (slow, 1 kg): 1.6129 / 0.8859 / 0.2336 deg (rig experiments: the targets are orderings and magnitudes).
# Plant and nominal model: the DERIVED bench set eha_bench_derived (Table 6-1 with D_P x10; Table 6-1 as printed
# needs 18,000-29,000 rpm: docs/eha_parameters.md); param_set: table_6_1 selects the thesis set.
# The true plant adds the load's inertia m r^2 and its gravity torque, which the nominal model lacks.
/**:
  ros__parameters:
    run: {name: ch6a_pid_drift_adaptive, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_bench_derived}
ehs_plant:
  ros__parameters:
    plant:
      dead_band: 31.4          # rad/s at t = 0 (10 % of the 314-rad/s pump limit)
      dead_band_end: 62.8      # ... at the end of the run
      param_set: eha_bench_derived
      substeps: 8       # ./ehs convergence: 8 -> 16 changes M_e by < 5 % (docs/convergence.md)
      initial_angle: 0.08726646259971647
      params: {m_load: 1.0}
ehs_controller:
  ros__parameters:
    output: {dead_zone: adaptive, dead_band: 31.4, adapt_time: 1.0}   # starts from the commissioned value
    trajectory: {type: ch6_slow}
    controller:
      type: pid
      params: {kp: 2250.0, ki: 125.0, kd: 11.5}
    observer:
      type: none
      params: {}
