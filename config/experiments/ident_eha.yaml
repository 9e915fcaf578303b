# Issue 19: the identification experiments of the EHA (docs/identification.md), each in closed loop around a
# safe, low-gain PID, recorded as bags; then
#   ./ehs identify runs/ident_eha/bags/multisine runs/ident_eha/bags/prbs runs/ident_eha/bags/ramps \
#       --validate runs/ident_eha/bags/chirp --out config/plants/eha_identified.yaml
# The simulated plant is the TEST set eha_ident_truth with a 10 % drive dead band, the encoder's quantisation and
# the transmitters' noise; on a rig, the same runs with the bridge (docs/identification.md, "Recording on a bench").
experiment:
  name: ident_eha
  title: "EHA identification experiments: multisine, PRBS, slow ramps (fit) and a chirp (validation)"
  semantics: lockstep
  runs:
    - {label: multisine, scenario: scenarios/ident_eha_multisine.yaml}
    - {label: prbs, scenario: scenarios/ident_eha_prbs.yaml}
    - {label: ramps, scenario: scenarios/ident_eha_ramps.yaml}
    - {label: chirp, scenario: scenarios/ident_eha_chirp.yaml}
