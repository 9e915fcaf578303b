# Issue 20: how robust are the Ch. 4 observer-based backstepping controllers to the parameters a lab gets wrong?
# The plant's J, B, beta_e, C_t and k_t each drawn uniformly within +-20 % of Table 3-1 (the nominal model keeps
# Table 3-1), Ch. 4's slow trajectory and disturbances, 1 kHz sampled (what the bench computes).  NOT in the thesis
# (Ch. 4 compares the three at the nominal plant only).  docs/tuning.md.
study:
  name: ch4_robustness
  title: "Ch. 4 slow: DESMO-BC vs DESO-BC vs SESO-BC under +-20 % plant parameter error"
  cases:
    - {label: DESMO-BC, scenario: scenarios/ch4_slow_desmo_bc.yaml}
    - {label: DESO-BC, scenario: scenarios/ch4_slow_deso_bc.yaml}
    - {label: SESO-BC, scenario: scenarios/ch4_slow_seso_bc.yaml}
  mode: monte_carlo
  samples: 100
  seed: 20
  vary:
    plant.params.J: {uniform: [-0.2, 0.2], relative: true}
    plant.params.B: {uniform: [-0.2, 0.2], relative: true}
    plant.params.beta_e: {uniform: [-0.2, 0.2], relative: true}
    plant.params.C_t: {uniform: [-0.2, 0.2], relative: true}
    plant.params.k_t: {uniform: [-0.2, 0.2], relative: true}
