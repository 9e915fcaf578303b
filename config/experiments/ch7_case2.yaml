# Ch. 7.3.2 case 2, 4x faster, 15 kg (Table 7-3), on the derived bench set (docs/eha_parameters.md).
experiment:
  name: ch7_case2
  title: "Ch. 7 case 2, 4x faster, 15 kg (Table 7-3): DESO-OFRC vs SESO-OFRC vs VF-PID"
  semantics: lockstep
  windows: [[15.0, 20.0]]
  runs:
    - {label: DESO-OFRC, scenario: scenarios/ch7_case2_deso_ofrc.yaml}
    - {label: SESO-OFRC, scenario: scenarios/ch7_case2_seso_ofrc.yaml}
    - {label: VF-PID, scenario: scenarios/ch7_case2_vfpid.yaml}
