# Ch. 5 slow trajectory under (5.49): the comparison of Table 5-3.
# In the ROS graph (1 kHz, zero-order hold) the NN-DOB SMC's reaching gain eta2 = 4.1e4 1/s cannot be
# realised and the valve saturates; the thesis's figures need the continuous semantics at 20 us
# (./ehs reproduce ch5; docs/reproduction.md).
experiment:
  name: ch5_slow
  title: "Ch. 5 slow trajectory: NN-DOB SMC vs RBF-SMC vs ESO-BC vs PID (Table 5-3)"
  semantics: lockstep
  windows: [[10.0, 20.0]]
  runs:
    - {label: NN-DOB SMC, scenario: scenarios/ch5_slow_nnsmc.yaml}
    - {label: RBF-SMC, scenario: scenarios/ch5_slow_rbfsmc.yaml}
    - {label: ESO-BC, scenario: scenarios/ch5_slow_esobc.yaml}
    - {label: PID, scenario: scenarios/ch5_slow_pid.yaml}
