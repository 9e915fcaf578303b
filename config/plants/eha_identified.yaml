# eha_identified: IDENTIFIED by ./ehs identify (docs/identification.md) - select it with param_set: eha_identified.
# Provenance, intervals, what the data could not identify and the validation: 'identified' below.
model: eha
source: identified by ./ehs identify from 3 bag(s) on 2026-12-18 (prior eha_bench_derived; see 'identified')
params:
  B: 39.99360964386873
  A_f: 37.87358734044462
  J_A: 0.17844324773876435
  D_A: 5.8442e-06
  D_P: 1.6263762911386945e-07
  beta_e: 1178995704.5206773
  C_t: 4.928826800487626e-12
  V01: 1.25e-05
  V02: 2.27e-05
  tau1: 81.84687487227899
  tau2: 3.9932688032935424
identified:
  tool: ehs identify (docs/identification.md)
  date: 2026-12-18T05:44:49+0000
  git_commit: d21c4fd486581fef70a7df96ff1f5d946b30a493
  prior: eha_bench_derived
  model: eha (2.9)-(2.14) + drive dead band
  bags:
  - path: runs/ident_eha/bags/multisine
    sha256: 556b3dcacf3539b92d587995497025868481dc657858868d7e9d2909cbb34faa
    samples: 29001
  - path: runs/ident_eha/bags/prbs
    sha256: 3190f9de77ed42ad2351947ff8bac03fa6475f8c47e08ae43f1024e61c6f8d0e
    samples: 29001
  - path: runs/ident_eha/bags/ramps
    sha256: b8b583668cdac5414fdebdba4c6a4142d5c8ae641cb61d25d123b4b52c39c155
    samples: 71001
  declared_load:
    m_load: 1.0
    r_drum: 0.05
    load_sign: 1.0
    J_A: J_total - m_load r_drum^2
    m_load_from_tau_gravity: 0.9989087880640086
  estimates:
    J_total:
      value: 0.18094324773876436
      ci95: 0.0001301674461403405
      unit: kg m^2
      doc: inertia about the shaft (J_A + m r^2)
      excitation: 0.9393036634257678
      identified: true
      why_not: ''
      caution: ''
    B:
      value: 39.99360964386873
      ci95: 0.01968433691939947
      unit: N m s/rad
      doc: viscous friction B_f
      excitation: 14.009380211785823
      identified: true
      why_not: ''
      caution: ''
    A_f:
      value: 37.87358734044462
      ci95: 0.01185141451460461
      unit: N m
      doc: Coulomb friction A_f
      excitation: 30.41666678491041
      identified: true
      why_not: ''
      caution: 'moves with C_t, D_P, dead_band, tau1 in a direction the records barely separate (eigenvalue ratio
        4.8e-05): a model error shifts them together'
    tau1:
      value: 81.84687487227899
      ci95: 0.20571096800179434
      unit: s/rad
      doc: S_f's first tanh slope
      excitation: 8.643579651754038
      identified: true
      why_not: ''
      caution: ''
    tau2:
      value: 3.9932688032935424
      ci95: 0.0020441185447244476
      unit: s/rad
      doc: S_f's second tanh slope
      excitation: 30.41666678491041
      identified: true
      why_not: ''
      caution: ''
    tau_gravity:
      value: 0.48979744332339553
      ci95: 0.00028445665442157486
      unit: N m
      doc: gravity torque of the load
      excitation: 1.3883859934415972
      identified: true
      why_not: ''
      caution: ''
    D_P:
      value: 1.6263762911386945e-07
      ci95: 4.32910208060026e-10
      unit: m^3/rad
      doc: pump displacement per commanded rad (D_P x the drive's speed gain)
      excitation: 133.32243448489658
      identified: true
      why_not: ''
      caution: 'moves with A_f, C_t, dead_band, tau1 in a direction the records barely separate (eigenvalue ratio
        4.6e-07): a model error shifts them together'
    C_t:
      value: 4.928826800487626e-12
      ci95: 1.3435554568791977e-14
      unit: m^3/(s Pa)
      doc: total leakage
      excitation: 130.69164219078343
      identified: true
      why_not: ''
      caution: 'moves with A_f, D_P, dead_band, tau1 in a direction the records barely separate (eigenvalue ratio
        4.6e-07): a model error shifts them together'
    beta_e:
      value: 1178995704.5206773
      ci95: 3651216.4202368045
      unit: Pa
      doc: effective bulk modulus
      excitation: 95.74972361386999
      identified: true
      why_not: ''
      caution: ''
    dead_band:
      value: 31.246621171793365
      ci95: 0.030436665708276547
      unit: rad/s
      doc: the drive's dead band b
      excitation: 1.732380043006746
      identified: true
      why_not: ''
      caution: ''
  not_identified: []
  fixed:
    D_A: 5.8442e-06
    V01: 1.25e-05
    V02: 2.27e-05
    omega_max: 314.0
    P_relief: 10000000.0
    K_relief: 1.0e-11
    K_check: 1.0e-11
    P_tank: 0.0
  drive:
    dead_band: 31.246621171793365
    unit: rad/s
    use: 'output.dead_zone: fixed with output.dead_band (docs/deadzone.md); plant.dead_band in a simulation of this
      bench'
  fit:
    segments:
    - 6000
    - 1200
    - 600
    cost: 49401.7803238113
    status: The maximum number of function evaluations is exceeded.
    residual_rms:
      angle: 8.648888941552788e-05
      p1: 29723.36959346704
      p2: 28523.259035665935
    noise:
      angle: 9.068996821169884e-05
      pressure: 47978.568735794805
    residual_over_noise:
      angle: 0.9536764773545369
      pressure: 0.6070067340887307
    weights:
      angle: 9.068996821169884e-05
      pressure: 47978.568735794805
    condition: 2178626.1645316333
    weak_directions:
    - eigenvalue_ratio: 4.5900486108179217e-07
      parameters:
        D_P: -0.702
        C_t: -0.712
    - eigenvalue_ratio: 4.8435910330347304e-05
      parameters:
        A_f: 0.771
        tau1: -0.46
        D_P: 0.253
        C_t: -0.23
        dead_band: 0.257
    correlations_above_0.9:
      D_P/C_t: 0.9946806211444374
    equation_error:
      theta:
        J: 0.2957544603677626
        B: 40.91084537569112
        A_f: 33.44579282259369
        tau1: 40.0
        tau2: 4.0
        tau_g: 0.53818777730962
        D_P: 1.454349085947645e-07
        C_t: 4.388782551959118e-12
        beta_e: 1187498693.0426474
        dead_band: 31.400000000000002
      torque_rms: 13.9021630051875
      flow_rms: 2.5781183841331994e-07
  validation:
  - record: chirp
    bag: runs/ident_eha/bags/chirp
    sha256: 9c0eee5ad960bdc3384c9c4be35ab97681bfc25682e0dbe066600279c6d60ab1
    mode: closed-loop replay of the bag's scenario
    nrmse_percent:
      identified:
        angle: 99.192232778444
        p1: 97.0305900068079
        p2: 97.14078918670312
      prior:
        angle: 87.32916205658745
        p1: 68.14935907601051
        p2: 66.84645068965615
