# Ch. 4 fast trajectory: the comparison of Table 4-3 (the text gives M_e 0.1133 / 0.2223 / 0.6686 deg).
experiment:
  name: ch4_fast
  title: "Ch. 4 fast trajectory: DESMO-BC vs DESO-BC vs SESO-BC (Table 4-3)"
  semantics: lockstep
  windows: [[10.0, 20.0]]
  runs:
    - {label: DESMO-BC, scenario: scenarios/ch4_fast_desmo_bc.yaml}
    - {label: DESO-BC, scenario: scenarios/ch4_fast_deso_bc.yaml}
    - {label: SESO-BC, scenario: scenarios/ch4_fast_seso_bc.yaml}
