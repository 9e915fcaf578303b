# Issue 20: are the TUNED DESO-OFRC gains (config/overlays/ch7_case1_deso_ofrc_tuned.yaml) better on plants they
# were NOT tuned on?  The tuning study's uncertainty (the load +-50 %; J_A, B, A_f, beta_e, C_t +-20 %) drawn
# afresh: 50 draws with another seed (the tuning set used seed 7), thesis gains vs TUNED, paired.
# Ch. 7.3.2 case 1 with the bench's sensors at 1 kHz; NOT in the thesis (docs/tuning.md).
study:
  name: ch7_tuned_check
  title: "Ch. 7 case 1 DESO-OFRC at 1 kHz: thesis gains vs TUNED on 50 fresh plants"
  cases:
    - {label: thesis gains, scenario: scenarios/tune_ch7_case1_deso_ofrc.yaml}
    - {label: TUNED, scenario: scenarios/tune_ch7_case1_deso_ofrc.yaml, overlay: overlays/ch7_case1_deso_ofrc_tuned.yaml}
  mode: monte_carlo
  samples: 50
  seed: 77
  vary:
    plant.params.m_load: {uniform: [-0.5, 0.5], relative: true}
    plant.params.J_A: {uniform: [-0.2, 0.2], relative: true}
    plant.params.B: {uniform: [-0.2, 0.2], relative: true}
    plant.params.A_f: {uniform: [-0.2, 0.2], relative: true}
    plant.params.beta_e: {uniform: [-0.2, 0.2], relative: true}
    plant.params.C_t: {uniform: [-0.2, 0.2], relative: true}
