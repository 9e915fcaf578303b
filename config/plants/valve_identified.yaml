# valve_identified: IDENTIFIED by ./ehs identify (docs/identification.md) - select it with param_set: valve_identified.
# Provenance, intervals, what the data could not identify and the validation: 'identified' below.
model: valve
source: identified by ./ehs identify from 2 bag(s) on 2026-12-15 (prior table_5_1; see 'identified')
params:
  J: 0.239537193906489
  B: 75.10258082205154
  D_m: 5.8e-05
  beta_e: 840932257.2878
  C_t: 1.4474829170489379e-12
  k_t: 1.098342634787055e-08
  P_s: 9999791.10531957
  V_t: 0.000116
  tau_c: 29.96822139407286
  tau_s: 45.505728960767364
  omega_s: 0.01
  c_f: 100.0
  C_0: 0.0
  C_2: 1.0e-12
identified:
  tool: ehs identify (docs/identification.md)
  date: 2026-12-15T20:11:56+0000
  git_commit: 879efb18cc7a9da7bc2e674b308a4cc8b8285f09+dirty
  prior: table_5_1
  model: valve (2.1)-(2.6) + valve dead band
  bags:
  - path: runs/ident_valve/bags/multisine
    sha256: dc2c34bc129db2e51fb2a5f2085df527e2d197251aea1b6751a63a5c5577d3ef
    samples: 19001
  - path: runs/ident_valve/bags/ramps
    sha256: c7d64694b57758fe664e3f20be5f73c1faa4c0b4cdc217a1f91445137a6540a6
    samples: 59001
  declared_load: null
  estimates:
    J:
      value: 0.239537193906489
      ci95: 0.00034965411206342253
      unit: kg m^2
      doc: inertia of the actuator and load
      excitation: 1.0784334621310379
      identified: true
      why_not: ''
      caution: ''
    B:
      value: 75.10258082205154
      ci95: 0.1351312405939472
      unit: N m s/rad
      doc: viscous friction
      excitation: 6.500613078950558
      identified: true
      why_not: ''
      caution: ''
    tau_c:
      value: 29.96822139407286
      ci95: 0.026357369683434755
      unit: N m
      doc: Coulomb friction
      excitation: 28.937141644724257
      identified: true
      why_not: ''
      caution: ''
    tau_s:
      value: 45.505728960767364
      ci95: 0.1298502288785262
      unit: N m
      doc: Stribeck (static excess) friction
      excitation: 10.932798564220283
      identified: true
      why_not: ''
      caution: ''
    beta_e:
      value: 840932257.2878
      ci95: 971868.4992466022
      unit: Pa
      doc: effective bulk modulus
      excitation: 38.83591431944232
      identified: true
      why_not: ''
      caution: ''
    C_t:
      value: 1.4474829170489379e-12
      ci95: 1.4983753594304048e-14
      unit: m^3/(s Pa)
      doc: internal leakage
      excitation: 22.088552651494737
      identified: true
      why_not: ''
      caution: ''
    k_t:
      value: 1.098342634787055e-08
      ci95: 3.699822889115213e-12
      unit: m^3/(s V Pa^0.5)
      doc: the valve's total load flow coefficient (2.5)
      excitation: 203.6972268683028
      identified: true
      why_not: ''
      caution: ''
    P_s:
      value: 9999791.10531957
      ci95: 280.8540452650646
      unit: Pa
      doc: supply pressure
      excitation: 1000000.0
      identified: true
      why_not: ''
      caution: ''
    dead_band:
      value: 0.0006253883281315025
      ci95: 0.0002579978999168165
      unit: V
      doc: the valve's dead band (overlap)
      excitation: 2.1061146922108938
      identified: false
      why_not: 95 % interval +-41 %
      caution: ''
  not_identified:
  - dead_band
  fixed:
    D_m: 5.8e-05
    V_t: 0.000116
    omega_s: 0.01
    c_f: 100.0
    C_0: 0.0
    C_2: 1.0e-12
    limit: 10.0
  drive:
    dead_band: 0.0006253883281315025
    unit: V
    use: 'output.dead_zone: fixed with output.dead_band (docs/deadzone.md); plant.dead_band in a simulation of this
      bench'
  fit:
    segments:
    - 6000
    - 1200
    - 600
    cost: 75133.61959205831
    status: '`ftol` termination condition is satisfied.'
    residual_rms:
      angle: 8.063455829832963e-05
      p1: 25028.89813139768
      p2: 25130.612945022498
    noise:
      angle: 9.068996821169884e-05
      pressure: 27121.83979411617
    residual_over_noise:
      angle: 0.8891232391889616
      pressure: 0.924707015770033
    weights:
      angle: 9.068996821169884e-05
      pressure: 27121.83979411617
    condition: 1066.0532895530869
    weak_directions: []
    correlations_above_0.9:
      C_t/dead_band: -0.9896944192764543
    equation_error:
      theta:
        J: 0.4297855469734657
        B: 43.28628697467565
        tau_c: 37.88918027829895
        tau_s: 40.0
        beta_e: 694359877.7231892
        C_t: 1.4628307815334196e-12
        k_t: 1.0962824881490271e-08
        P_s: 9999734.752112897
        dead_band: 0.0
      torque_rms: 18.05617475278009
      flow_rms: 7.889391394106708e-07
  validation:
  - record: chirp
    bag: runs/ident_valve/bags/chirp
    sha256: 5abf00e0934b0849c5dfa3d9549ffd7aa254cf450e5be364d463e59da3fb7498
    mode: closed-loop replay of the bag's scenario
    nrmse_percent:
      identified:
        angle: 99.97112060447377
        p1: 99.3379742147183
        p2: 99.34220468779763
      prior:
        angle: 99.7433192709832
        p1: 67.9618433624629
        p2: 67.96992003414165
