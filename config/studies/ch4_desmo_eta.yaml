# Issue 20: why DESMO-BC loses the loop on some plants of ch4_robustness.yaml (15 of 100 draws above 10 deg, mostly
# with lower beta_e and k_t than nominal): the same 100 paired draws (seed 20) with the thesis's switching gains and
# with eta2 x3 or eta1 x3 (each with its boundary layer x3: the same in-layer gain).  NOT in the thesis (docs/tuning.md).
study:
  name: ch4_desmo_eta
  title: "Ch. 4 slow DESMO-BC under +-20 % plant error: the switching gains of (4.3)-(4.4)"
  cases:
    - {label: DESMO-BC, scenario: scenarios/ch4_slow_desmo_bc.yaml}
    - {label: eta2 x3, scenario: scenarios/ch4_slow_desmo_bc.yaml, overlay: overlays/ch4_slow_desmo_bc_eta2x3.yaml}
  mode: monte_carlo
  samples: 100
  seed: 20
  vary:
    plant.params.J: {uniform: [-0.2, 0.2], relative: true}
    plant.params.B: {uniform: [-0.2, 0.2], relative: true}
    plant.params.beta_e: {uniform: [-0.2, 0.2], relative: true}
    plant.params.C_t: {uniform: [-0.2, 0.2], relative: true}
    plant.params.k_t: {uniform: [-0.2, 0.2], relative: true}
