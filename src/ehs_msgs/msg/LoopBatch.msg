# Consecutive samples of the real-time loop, column by column: what the telemetry tap publishes on
# ehs/loop_batch for recorders (docs/realtime.md, "Recording the real-time loop").  Twenty samples a
# message at 1 kHz is 50 messages/s instead of 6,000, so a recorder with a short history
# (ros2 bag record -a keeps 10 messages) loses nothing through a stall of 200 ms.
std_msgs/Header header      # stamp = the first sample's (the loop's clock)
string controller           # controller type
string observer             # observer label ('none' without one)
uint64 first_sample         # sample counter of the first sample
uint32 count                # samples in this message
string[] columns            # the quantities, in order: k, t, stamp, angle, p1, p2, encoder_counts, valid
                            # (bits: angle, p1, p2), r, r_d, r_dd, r_ddd, u, u_raw, saturated, e1, safe,
                            # applied, d1, d2, d1_rate, truth (1 = truth.* valid), truth_k, truth_t,
                            # virtual.<name>..., state.<name>..., rate.<name>..., truth.x1 ... truth.p2,
                            # truth_state.<name>...  [SI units, as the per-sample messages]
float64[] values            # count x len(columns), sample after sample: values[i * len(columns) + j]
string[] reasons            # count entries: the safe-state reason of each sample's command ('' = none)
