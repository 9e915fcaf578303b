# Issue 19: the identification experiments of the valve system (2.1)-(2.6) (docs/identification.md), each in closed
# loop around a safe, low-gain PID, recorded as bags; then
#   ./ehs identify --model valve --prior table_5_1 runs/ident_valve/bags/multisine runs/ident_valve/bags/ramps \
#       --validate runs/ident_valve/bags/chirp --out config/plants/valve_identified.yaml
# The simulated plant is the TEST set valve_ident_truth with the encoder's quantisation and the transmitters' noise.
experiment:
  name: ident_valve
  title: "Valve-system identification experiments: multisine, slow ramps (fit) and a chirp (validation)"
  semantics: lockstep
  runs:
    - {label: multisine, scenario: scenarios/ident_valve_multisine.yaml}
    - {label: ramps, scenario: scenarios/ident_valve_ramps.yaml}
    - {label: chirp, scenario: scenarios/ident_valve_chirp.yaml}
