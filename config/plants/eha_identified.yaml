# eha_identified: IDENTIFIED by ./ehs identify (docs/identification.md) - select it with param_set: eha_identified.
# Provenance, intervals, what the data could not identify and the validation: 'identified' below.
model: eha
source: identified by ./ehs identify from 3 bag(s) on 2026-12-15 (prior eha_bench_derived; see 'identified')
params:
  B: 40.020337185112886
  A_f: 37.94923958735867
  J_A: 0.18051791267859466
  D_A: 5.8442e-06
  D_P: 1.6228783071867333e-07
  beta_e: 1200455538.0409338
  C_t: 4.909233217763691e-12
  V01: 1.25e-05
  V02: 2.27e-05
  tau1: 81.02948186357519
  tau2: 3.9990459062333774
identified:
  tool: ehs identify (docs/identification.md)
  date: 2026-12-15T19:59:39+0000
  git_commit: 8df14443c3527c06a8d6b7b7f4a6d547a9e6ceaa
  prior: eha_bench_derived
  model: eha (2.9)-(2.14) + drive dead band
  bags:
  - path: runs/ident_eha/bags/multisine
    sha256: db8569a34aa804f965e160dbaa42292f988154fd3998f9df99508086c14cb63e
    samples: 29001
  - path: runs/ident_eha/bags/prbs
    sha256: 6d8bd78a2d395878e72ddf83b3adb921c91222c5a592c48d79f0646b8775d638
    samples: 29001
  - path: runs/ident_eha/bags/ramps
    sha256: ce1bda19b45dec14d6fc593c98f61779e4afb5ee057724a708bccc209357d104
    samples: 71001
  declared_load:
    m_load: 1.0
    r_drum: 0.05
    load_sign: 1.0
    J_A: J_total - m_load r_drum^2
    m_load_from_tau_gravity: 1.000505004326569
  estimates:
    J_total:
      value: 0.18301791267859466
      ci95: 0.0001808227365514955
      unit: kg m^2
      doc: inertia about the shaft (J_A + m r^2)
      excitation: 0.9393036634259516
      identified: true
      why_not: ''
      caution: ''
    B:
      value: 40.020337185112886
      ci95: 0.01819698415066897
      unit: N m s/rad
      doc: viscous friction B_f
      excitation: 14.009380211787702
      identified: true
      why_not: ''
      caution: ''
    A_f:
      value: 37.94923958735867
      ci95: 0.015801746769135892
      unit: N m
      doc: Coulomb friction A_f
      excitation: 30.41666678488754
      identified: true
      why_not: ''
      caution: 'moves with tau1 in a direction the records barely separate (eigenvalue ratio 5.6e-05): a model error
        shifts them together'
    tau1:
      value: 81.02948186357519
      ci95: 0.3121197505944498
      unit: s/rad
      doc: S_f's first tanh slope
      excitation: 8.643579651754038
      identified: true
      why_not: ''
      caution: 'moves with A_f in a direction the records barely separate (eigenvalue ratio 5.6e-05): a model error
        shifts them together'
    tau2:
      value: 3.9990459062333774
      ci95: 0.0028466498459794203
      unit: s/rad
      doc: S_f's second tanh slope
      excitation: 30.41666678488754
      identified: true
      why_not: ''
      caution: ''
    tau_gravity:
      value: 0.49058012003395746
      ci95: 0.0003633973991598686
      unit: N m
      doc: gravity torque of the load
      excitation: 1.3883859937887597
      identified: true
      why_not: ''
      caution: ''
    D_P:
      value: 1.6228783071867333e-07
      ci95: 2.9193806626922783e-10
      unit: m^3/rad
      doc: pump displacement per commanded rad (D_P x the drive's speed gain)
      excitation: 133.32243448502572
      identified: true
      why_not: ''
      caution: 'moves with C_t in a direction the records barely separate (eigenvalue ratio 2.2e-06): a model error
        shifts them together'
    C_t:
      value: 4.909233217763691e-12
      ci95: 9.043112837494235e-15
      unit: m^3/(s Pa)
      doc: total leakage
      excitation: 130.69164219091056
      identified: true
      why_not: ''
      caution: 'moves with D_P in a direction the records barely separate (eigenvalue ratio 2.2e-06): a model error
        shifts them together'
    beta_e:
      value: 1200455538.0409338
      ci95: 2593231.2300296156
      unit: Pa
      doc: effective bulk modulus
      excitation: 95.74972361390361
      identified: true
      why_not: ''
      caution: ''
    dead_band:
      value: 31.401390995154962
      ci95: 0.02042245579874925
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
    dead_band: 31.401390995154962
    unit: rad/s
    use: 'output.dead_zone: fixed with output.dead_band (docs/deadzone.md); plant.dead_band in a simulation of this
      bench'
  fit:
    segments:
    - 6000
    - 1200
    - 600
    cost: 5869.454425073183
    status: The maximum number of function evaluations is exceeded.
    residual_rms:
      angle: 8.54416512775413e-05
      p1: 25708.479425717305
      p2: 25506.345546859266
    noise:
      angle: 9.068996821169884e-05
      pressure: 47978.568735794805
    residual_over_noise:
      angle: 0.9421290244373409
      pressure: 0.5337260606355617
    weights:
      angle: 9.068996821169884e-05
      pressure: 47978.568735794805
    condition: 460455.29075269395
    weak_directions:
    - eigenvalue_ratio: 2.1717635133811295e-06
      parameters:
        D_P: -0.702
        C_t: -0.712
    - eigenvalue_ratio: 5.622545638999366e-05
      parameters:
        A_f: -0.764
        tau1: 0.635
    correlations_above_0.9:
      A_f/tau1: -0.9402075721593706
      D_P/C_t: 0.994732834675263
    equation_error:
      theta:
        J: 0.2957544603634633
        B: 40.91084537571193
        A_f: 33.44579282258578
        tau1: 40.0
        tau2: 4.0
        tau_g: 0.5381877774443404
        D_P: 1.4543490859477914e-07
        C_t: 4.38878255195958e-12
        beta_e: 1187498693.0426
        dead_band: 31.400000000000002
      torque_rms: 13.90216300519367
      flow_rms: 2.578118384133414e-07
  validation:
  - record: chirp
    bag: runs/ident_eha/bags/chirp
    sha256: e4f992465af948a883bbe8350bb36caa1a04ab520539729e42fef95987dec460
    mode: closed-loop replay of the bag's scenario
    nrmse_percent:
      identified:
        angle: 98.33899644397125
        p1: 94.67232550202932
        p2: 95.32436262600656
      prior:
        angle: 87.32916205658746
        p1: 68.14935907601051
        p2: 66.84645068965617
