# Ch. 4 open-loop observer test (Fig. 4-2): u = 5 sin(2 pi t), the dual ESMO with omega = 450, 400, 350.
# The comparison is of estimation errors (the report's estimation table); tracking metrics are not meaningful.
experiment:
  name: ch4_openloop
  title: "Ch. 4 open-loop dual ESMO for omega = 450, 400, 350 (Fig. 4-2)"
  semantics: lockstep
  runs:
    - {label: omega 450, scenario: scenarios/ch4_openloop_w450.yaml}
    - {label: omega 400, scenario: scenarios/ch4_openloop_w400.yaml}
    - {label: omega 350, scenario: scenarios/ch4_openloop_w350.yaml}
