"""Topic names and QoS profiles of the node graph (remap them with --ros-args -r)."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SENSOR_STATE = "ehs/sensor_state"
COMMAND = "ehs/command"
JOINT_STATES = "ehs/joint_states"
TRUTH = "ehs/truth"
CONTROLLER_STATE = "ehs/controller_state"
ESTIMATE = "ehs/estimate"
LOOP_BATCH = "ehs/loop_batch"                 # LoopBatch: the real-time loop's samples, N per message (the tap)
RUN_DONE = "ehs/run_done"
# Internal topics live under ehs/_internal/: a name token that starts with "_" makes a topic hidden,
# so `ros2 topic list` and `ros2 bag record -a` leave it out (--include-hidden-topics shows it).
INTERNAL = "ehs/_internal"
RECORDER_PROGRESS = INTERNAL + "/recorder_progress"   # UInt64: the last sample a recorder holds
ACTUATOR_STATUS = "ehs/actuator_status"       # ActuatorStatus: the bridge's (or the real-time sim's) state
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"

# Lockstep needs every sample and every command: reliable, deep enough for bursts.
LOOP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# The publishers of the loop keep a deep history: a recorder that falls behind (it shares the
# CPUs with the loop) catches up instead of losing samples.  Depth does not change lockstep,
# where one sample is in flight; the loop's own readers keep LOOP's depth.
LOOP_PUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Telemetry (truth, controller state, estimates, joint states): reliable, with a history deep
# enough (10 s at 1 kHz) that a recorder which falls behind catches up instead of losing samples.
TELEMETRY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# End-of-run marker: latched so a late subscriber still sees it.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
