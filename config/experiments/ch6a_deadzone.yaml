# Issue 19: Ch. 6.3.2 a) with a dead zone in the simulated pump drive that drifts from 10 % to 20 % of
# full speed over the run, uncompensated and with the adaptive dead-zone inverse (docs/deadzone.md),
# beside the thesis's case without a dead zone.  NOT in the thesis (Ch. 8: future work).
experiment:
  name: ch6a_deadzone
  title: "Ch. 6 slow trajectory, 1 kg, a drifting drive dead zone: uncompensated vs adaptive inverse"
  semantics: lockstep
  windows: [[20.0, 40.0]]
  runs:
    - {label: ESMOBC, scenario: scenarios/ch6a_esmobc.yaml}
    - {label: ESMOBC dead zone, scenario: scenarios/ch6a_esmobc_drift.yaml}
    - {label: ESMOBC dead zone adaptive, scenario: scenarios/ch6a_esmobc_drift_adaptive.yaml}
    - {label: PID, scenario: scenarios/ch6a_pid.yaml}
    - {label: PID dead zone, scenario: scenarios/ch6a_pid_drift.yaml}
    - {label: PID dead zone adaptive, scenario: scenarios/ch6a_pid_drift_adaptive.yaml}
