# Ch. 7.3.2 case 1, slow, 10 kg (Table 7-2), on the derived bench set (docs/eha_parameters.md).
experiment:
  name: ch7_case1
  title: "Ch. 7 case 1, slow, 10 kg (Table 7-2): DESO-OFRC vs SESO-OFRC vs VF-PID"
  semantics: lockstep
  windows: [[20.0, 40.0]]
  runs:
    - {label: DESO-OFRC, scenario: scenarios/ch7_case1_deso_ofrc.yaml}
    - {label: SESO-OFRC, scenario: scenarios/ch7_case1_seso_ofrc.yaml}
    - {label: VF-PID, scenario: scenarios/ch7_case1_vfpid.yaml}
