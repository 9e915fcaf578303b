# Issue 20: the thesis's DESO-OFRC gains vs the gains ./ehs tune found for the bench
# (config/studies/ch7_deso_ofrc_tune.yaml), on Ch. 7.3.2 case 1 with the bench's encoder and transmitters at 1 kHz.
# The TUNED run is the scenario with the overlay on top; its M_e here is the tuning study's nominal-plant M_e
# (the lockstep check makes it the offline run's, command for command).  TUNED gains are not the thesis's.
experiment:
  name: ch7_case1_tuned
  title: "Ch. 7 case 1 DESO-OFRC at 1 kHz, bench sensors: thesis gains vs TUNED (./ehs tune)"
  semantics: lockstep
  windows: [[20.0, 40.0]]
  runs:
    - {label: DESO-OFRC thesis gains, scenario: scenarios/tune_ch7_case1_deso_ofrc.yaml}
    - {label: DESO-OFRC TUNED, scenario: scenarios/tune_ch7_case1_deso_ofrc.yaml,
       overlay: overlays/ch7_case1_deso_ofrc_tuned.yaml}
