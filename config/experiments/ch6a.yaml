# Ch. 6.3.2 a): slow trajectory, 1 kg (Table 6-2), on the derived bench set (docs/eha_parameters.md).
experiment:
  name: ch6a
  title: "Ch. 6 slow trajectory, 1 kg (Table 6-2): ESMOBC vs PID vs PIDVFF vs STW"
  semantics: lockstep
  windows: [[20.0, 40.0]]
  runs:
    - {label: ESMOBC, scenario: scenarios/ch6a_esmobc.yaml}
    - {label: PID, scenario: scenarios/ch6a_pid.yaml}
    - {label: PIDVFF, scenario: scenarios/ch6a_pidvff.yaml}
    - {label: STW, scenario: scenarios/ch6a_stw.yaml}
