# Issue 19: the pump drive's dead zone and its compensation (docs/deadzone.md) on all three Ch. 6.3.2 cases,
# for ESMOBC and the PID: a dead band of 10 % of full speed (31.4 rad/s), constant or drifting to twice that
# over the run (plant.dead_band_end), uncompensated, with the fixed inverse (the commissioned 31.4 rad/s) and
# with the adaptive inverse.  NOT in the thesis (Ch. 8.2 names the drive's dead zone as future work; E-10).
# The points with no dead band in the plant are the reference; dead_band 0 with dead_band_end 62.8 drifts from
# zero (a dead zone that opens during the run).  The two 'top speed' cases are a drive without a dead band whose
# top speed is what a 31.4 rad/s dead band leaves, 282.6 rad/s (a DC motor's friction takes the same speed off
# the top: docs/deadzone.md); their point 0 tells what a compensation can at best give back.
study:
  name: ch6_deadzone
  title: "Ch. 6 a)-c): a 10 % drive dead band, constant or drifting x2, none / fixed / adaptive inverse"
  cases:
    - {label: a ESMOBC, scenario: scenarios/ch6a_esmobc.yaml}
    - {label: a PID, scenario: scenarios/ch6a_pid.yaml}
    - {label: b ESMOBC, scenario: scenarios/ch6b_esmobc.yaml}
    - {label: b PID, scenario: scenarios/ch6b_pid.yaml}
    - {label: c ESMOBC, scenario: scenarios/ch6c_esmobc.yaml}
    - {label: c PID, scenario: scenarios/ch6c_pid.yaml}
    - {label: c ESMOBC top speed, scenario: scenarios/ch6c_esmobc.yaml, overlay: overlays/plant/drive_top_speed_282.yaml}
    - {label: c PID top speed, scenario: scenarios/ch6c_pid.yaml, overlay: overlays/plant/drive_top_speed_282.yaml}
  mode: grid
  vary:
    plant.dead_band: {values: [0.0, 31.4]}
    plant.dead_band_end: {values: [-1.0, 62.8]}
    output.dead_zone: {values: [none, fixed, adaptive]}
    output.dead_band: {values: [31.4]}
    output.adapt_time: {values: [1.0]}
