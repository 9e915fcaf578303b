# Issue 19: Ch. 6.3.2 a) ESMOBC (slow, 1 kg) on the TEST plant eha_ident_truth, with the model ./ehs identify found from the identification bags (config/plants/eha_identified.yaml) as the nominal model.
# ESMOBC with the identified model must track within 10 % of ESMOBC with the true model (docs/identification.md).
# Otherwise as ch6a_esmobc.yaml (gains, observer bandwidth, trajectory, load).
/**:
  ros__parameters:
    run: {name: ident_ch6a_esmobc_identified, dt: 0.001, duration: 40.0, mode: lockstep, window_t0: 20.0, window_t1: 40.0}
    model: {type: eha, param_set: eha_identified}
ehs_plant:
  ros__parameters:
    plant:
      param_set: eha_ident_truth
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
