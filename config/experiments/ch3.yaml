# Ch. 3 (3.44)-(3.46): no disturbance, then mismatched from 20 s, then both from 40 s (Tables 3-2 to 3-5).
experiment:
  name: ch3
  title: "Ch. 3: DOB-BC vs ESOBC vs 2-ESOBC vs UDEBC, three disturbance phases (Tables 3-2 to 3-5)"
  semantics: lockstep
  windows: [[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]]
  runs:
    - {label: DOB-BC, scenario: scenarios/ch3_dob_bc.yaml}
    - {label: ESOBC, scenario: scenarios/ch3_esobc.yaml}
    - {label: 2-ESOBC, scenario: scenarios/ch3_2esobc.yaml}
    - {label: UDEBC, scenario: scenarios/ch3_udebc.yaml}
