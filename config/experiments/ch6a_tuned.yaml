# Issue 20: the thesis's ESMOBC gains vs the gains ./ehs tune chose on the Pareto front
# (config/studies/ch6a_esmobc_tune.yaml), on Ch. 6.3.2 a) with the bench's encoder and transmitters at 1 kHz.
# TUNED gains are not the thesis's.
experiment:
  name: ch6a_tuned
  title: "Ch. 6 a) ESMOBC at 1 kHz, bench sensors: thesis gains vs TUNED (./ehs tune)"
  semantics: lockstep
  windows: [[20.0, 40.0]]
  runs:
    - {label: ESMOBC thesis gains, scenario: scenarios/tune_ch6a_esmobc.yaml}
    - {label: ESMOBC TUNED, scenario: scenarios/tune_ch6a_esmobc.yaml, overlay: overlays/ch6a_esmobc_tuned.yaml}
