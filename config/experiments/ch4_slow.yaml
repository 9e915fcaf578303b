# Ch. 4 slow trajectory (4.39) under (4.39)'s disturbances: the comparison of Table 4-2.
# The three scenarios carry the thesis's gains; nothing is tuned here.
# Thesis Table 4-2: DESMO-BC 0.0864 / 0.0578 / 0.0255, DESO-BC 0.1818 / 0.1185 / 0.0548,
# SESO-BC 0.4877 / 0.3188 / 0.1196 deg (M_e / mu_e / sigma_e; continuous semantics).
# Here: the ROS graph in lockstep at 1 kHz (sampled semantics), so the numbers are
# those of `./ehs reproduce ch4 --semantics sampled` (docs/reproduction.md).
experiment:
  name: ch4_slow
  title: "Ch. 4 slow trajectory: DESMO-BC vs DESO-BC vs SESO-BC (Table 4-2)"
  semantics: lockstep
  storage: mcap
  windows: [[10.0, 20.0]]
  runs:
    - label: DESMO-BC
      scenario: scenarios/ch4_slow_desmo_bc.yaml
    - label: DESO-BC
      scenario: scenarios/ch4_slow_deso_bc.yaml
    - label: SESO-BC
      scenario: scenarios/ch4_slow_seso_bc.yaml
