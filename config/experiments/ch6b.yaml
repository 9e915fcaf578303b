# Ch. 6.3.2 b): slow trajectory, 21 kg (Table 6-3), on the derived bench set (docs/eha_parameters.md).
experiment:
  name: ch6b
  title: "Ch. 6 slow trajectory, 21 kg (Table 6-3): ESMOBC vs PID vs PIDVFF vs STW"
  semantics: lockstep
  windows: [[20.0, 40.0]]
  runs:
    - {label: ESMOBC, scenario: scenarios/ch6b_esmobc.yaml}
    - {label: PID, scenario: scenarios/ch6b_pid.yaml}
    - {label: PIDVFF, scenario: scenarios/ch6b_pidvff.yaml}
    - {label: STW, scenario: scenarios/ch6b_stw.yaml}
