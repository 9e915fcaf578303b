# QoS overrides for the stock `ros2 bag record` of the real-time loop's per-sample topics (Jazzy PC):
#   ros2 bag record -a -s mcap --qos-profile-overrides-path config/rosbag2_qos.yaml
# rosbag2 subscribes with the publishers' reliability and durability but a short history (10); a
# recorder process that stalls for more than 10 ms at 1 kHz then drops samples at its own reader.
# 10,000 samples = 10 s, as the publishers keep. NOT verified on the development VM (its rosbag2,
# built from source against rclpy from PyPI, rejects override files); docs/realtime.md.
/ehs/sensor_state:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/command:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/controller_state:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/truth:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/joint_states:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/desmo:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/deso:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/dob:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/esmo:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/eso:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/eso_dob:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/levant:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/nndob:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/none:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
/ehs/estimate/ude:
  history: keep_last
  depth: 10000
  reliability: reliable
  durability: volatile
