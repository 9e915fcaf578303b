# Ch. 6.3.2 c): fast trajectory, 1 kg (Table 6-4), on the derived bench set (docs/eha_parameters.md).
experiment:
  name: ch6c
  title: "Ch. 6 fast trajectory, 1 kg (Table 6-4): ESMOBC vs PID vs PIDVFF vs STW"
  semantics: lockstep
  windows: [[8.0, 10.0]]
  runs:
    - {label: ESMOBC, scenario: scenarios/ch6c_esmobc.yaml}
    - {label: PID, scenario: scenarios/ch6c_pid.yaml}
    - {label: PIDVFF, scenario: scenarios/ch6c_pidvff.yaml}
    - {label: STW, scenario: scenarios/ch6c_stw.yaml}
