# diagnostic_aggregator analyzers for the ehs nodes' /diagnostics, so that rqt_robot_monitor (which
# shows /diagnostics_agg) groups the nodes' health under "EHS" (docs/usage.md, "Live plots"):
#   ros2 run diagnostic_aggregator aggregator_node --ros-args \
#       --params-file config/diagnostics/ehs_analyzers.yaml
#   ros2 run rqt_robot_monitor rqt_robot_monitor
# Each node publishes one DiagnosticStatus named "<node>: <role>" at 1 Hz (level OK / WARN / ERROR,
# its counters as key-values); tests/architecture/test_diagnostics.py checks that every role the
# nodes publish is matched by exactly one analyzer below.
analyzers:
  ros__parameters:
    path: EHS
    pub_rate: 1.0
    plant:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Plant (simulation)
      contains: [": plant"]
      timeout: 5.0
    bridge:
      type: diagnostic_aggregator/GenericAnalyzer
      path: CAN bridge (bench)
      contains: [": bridge"]
      timeout: 5.0
    controller:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Controller
      contains: [": controller"]
      timeout: 5.0
    loop:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Real-time loop (rt_loop)
      contains: [": loop"]
      timeout: 5.0
