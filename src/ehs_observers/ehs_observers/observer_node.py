"""Observer node: one observer on the loop's sensor and command streams.

It runs beside the controller as a *shadow*: several observer nodes on the same
data each publish ``ehs/estimate/<name>`` while the controller uses its own
active observer, so a run compares estimators on identical data.

For sample k the observer integrates over [t_(k-1), t_k] with the command that
was held there: the last ``ehs/command`` received before sample k (in lockstep,
exactly the answer to sample k-1).  ``~/name`` (default: the observer type)
names the output topic, so two nodes can run the same type with other gains.

Observers adapted by the controller's signals (the Ch. 5 NN-DOB, which learns on
the controller's sliding variable) also need ``ehs/controller_state`` of sample
k-1; in lockstep sample k then waits for both, so the shadow computes exactly
what the controller's own copy computes.
"""
from __future__ import annotations

import time

from rclpy.node import Node

from ehs_core.registry import OBSERVERS
from ehs_core.schema import observer_config, observer_specs
from ehs_core.signals import Command
from ehs_msgs.msg import ActuatorCommand, ControllerState, SensorState, StateEstimate
from ehs_ros import convert, topics
from ehs_ros.node import EhsNode
from ehs_ros.param_binder import ParamBinder
from ehs_ros.runner import run
from ehs_runtime.scenario import OBSERVER_NODE


class ObserverNode(EhsNode, Node):
    SETTLE = 0.5   # s
    # s: after the run ended, give up on samples or commands that do not come.  Longer than a reliable
    # writer's repair of a lost packet: Fast DDS resends on its heartbeat, every 3 s by default (CI: a
    # command delayed that way arrived after a 2-s drain had given up on it)
    DRAIN = 10.0

    def __init__(self, name: str = OBSERVER_NODE, **node_options):
        super().__init__(name, **node_options)
        self.binder = ParamBinder(self, observer_config, observer_specs)
        cfg = self.cfg = self.binder.config
        self.obs = OBSERVERS.resolve(cfg.observer_type)(cfg.observer_params, cfg.nominal.model)
        self.label = cfg.label
        self.lockstep = cfg.run.mode == "lockstep"
        self.dt = cfg.run.dt
        self.u_held = 0.0
        self.last_k = None
        self.t_prev = None
        self.t0_stamp = None
        self.cmds: dict = {}
        self.pending: dict = {}
        self.states: dict = {}
        self.feedback = self.obs.feedback if self.obs.adapted_by_controller else None
        # the controller's input checks (ehs_core.safety): a NaN, invalid or implausible sample, or one
        # whose counter or stamp does not advance, is not estimated on - one NaN used to poison the
        # observer's state for good, and a real-time dt <= 0 divided by zero and ended the node (issue 31)
        from ehs_core.safety import SensorGuard
        self.guard = SensorGuard(cfg.guard, cfg.nominal.model.angle_range, needs_pressures=self.obs.uses_pressures)
        self.rejected = 0
        self._last_reject = ""
        self.state_held = None
        self.pub = self.create_publisher(StateEstimate, f"{topics.ESTIMATE}/{self.label}", topics.TELEMETRY)
        # a shadow observer is off the lockstep (the plant does not wait for it): its readers keep as
        # deep a history as the writers (TELEMETRY, 10 s), so that one that falls behind under load
        # catches up instead of losing samples (LOOP's 100 lost 231 of 501 in a CI run)
        self.sub_cmd = self.create_subscription(ActuatorCommand, topics.COMMAND, self.on_command, topics.TELEMETRY)
        if self.feedback is not None:
            self.create_subscription(ControllerState, topics.CONTROLLER_STATE, self.on_controller_state,
                                     topics.TELEMETRY)
        self.sub_sensor = None
        self._matched_at = None
        # Lockstep handshake: subscribe to the samples only once the command stream is matched, so
        # that the plant, which waits for its sensor subscribers, cannot start before we can pair
        # sample k with the command answering k-1.
        self._match_timer = self.create_timer(0.01, self._subscribe_when_matched)
        from std_msgs.msg import UInt64
        self.create_subscription(UInt64, topics.RUN_DONE, self.on_done, topics.LATCHED)
        self.final = None                      # the run's last sample, once the plant said it ended
        self.t_last_sample = time.monotonic()
        self.create_timer(0.1, self._check_done)
        self.get_logger().info(f"shadow observer {cfg.observer_type} -> {topics.ESTIMATE}/{self.label}")

    def _subscribe_when_matched(self):
        """DDS matching is asymmetric: our reader can see the controller's writer before that writer
        sees us, and a command sent in between is lost to us for good.  So after the match we wait
        ``SETTLE`` more before joining the sample stream (the plant waits for us there)."""
        if self.sub_sensor is not None:
            return
        now = time.monotonic()
        if self.lockstep and self.sub_cmd.get_publisher_count() < 1:
            self._matched_at = None
            return
        if self._matched_at is None:
            self._matched_at = now
        if not self.lockstep or now - self._matched_at >= self.SETTLE:
            self.sub_sensor = self.create_subscription(SensorState, topics.SENSOR_STATE, self.on_sensor,
                                                       topics.TELEMETRY)
            self._match_timer.cancel()

    def on_command(self, msg: ActuatorCommand):
        self.t_last_sample = time.monotonic()          # the drain waits from the last arrival of either
        self.u_held = msg.value
        if self.lockstep:               # only lockstep pairs sample k with command k-1; real time holds the last
            self.cmds[msg.sample] = msg.value
            self._drain()

    def on_controller_state(self, msg: ControllerState):
        c = Command(u=msg.command, u_raw=msg.command_raw, saturated=msg.saturated, e1=msg.tracking_error,
                    virtual_names=tuple(msg.virtual_names), virtual=tuple(msg.virtual_controls),
                    safe=msg.safe_state, reason=msg.reason)
        self.state_held = c
        if self.lockstep:               # real time: one entry per sample, never taken (3.6 M an hour; issue 31)
            self.states[msg.sample] = c
            self._drain()

    def on_sensor(self, msg: SensorState):
        self.t_last_sample = time.monotonic()
        if self.last_k is not None and msg.sample <= self.last_k:
            return                                    # a lockstep resend: already estimated
        if not self.lockstep:
            if self.feedback is not None and self.state_held is not None:
                self.feedback(self.state_held)         # real time: the last controller state
            self._estimate(msg, self.u_held)          # real time: the last command received
            return
        # Lockstep: sample k is estimated with the command answering k-1.  Sensor and command
        # come from different publishers, whose order DDS does not fix here: wait for it.
        self.pending[msg.sample] = msg
        self._drain()

    def _drain(self):
        while self.pending:
            k = min(self.pending)
            fb_ready = self.feedback is None or k - 1 in self.states
            if self.last_k is None or (k - 1 in self.cmds and fb_ready):
                u = self.cmds.pop(k - 1, 0.0)
                if self.feedback is not None and k - 1 in self.states:
                    self.feedback(self.states.pop(k - 1))
                self._estimate(self.pending.pop(k), u)
            else:
                return

    def _estimate(self, msg: SensorState, u: float):
        pending = self.binder.take_pending()
        if pending is not None:                  # validated; applied between two samples
            self.cfg = pending
            self.guard.configure(pending.guard)
            self.obs.model = pending.nominal.model
            self.obs.set_params(pending.observer_params)
            self.get_logger().info("parameters updated")
        if self.lockstep:
            m = convert.measurement(msg, t=msg.sample * self.dt)
        else:
            s = convert.stamp_to_s(msg.header.stamp)
            self.t0_stamp = s if self.t0_stamp is None else self.t0_stamp
            m = convert.measurement(msg, t=s - self.t0_stamp)
        reason = self.guard.check(m)
        if reason:
            self.rejected += 1
            self.last_k = msg.sample                  # handled (not estimated on): the run's end still counts
            if reason != self._last_reject:
                self.get_logger().warning(f"sample not estimated on: {reason}")
                self._last_reject = reason
            return
        dt = self.dt if self.t_prev is None else m.t - self.t_prev
        est = self.obs.step(m, u, dt)
        self.t_prev, self.last_k = m.t, msg.sample
        e = convert.estimate_msg(est, msg.sample, m.t)
        e.observer = self.label
        self.pub.publish(e)

    def on_done(self, msg):
        """The plant ended the run at sample ``msg.data``: finish once that sample is estimated (the
        samples before it may still wait in our reader's history - a shadow observer is off the
        lockstep, so it can lag), or after DRAIN seconds without a new sample (one was lost)."""
        self.final = int(msg.data)
        self._check_done()

    def _check_done(self):
        if self.final is None or self.done:
            return
        if self.last_k is not None and self.last_k >= self.final:
            self.done = True
        elif time.monotonic() - self.t_last_sample > self.DRAIN:
            # gave up: a sample or the command answering it never came.  In lockstep that is this
            # node's own failure (exit 1), not a clean end: its estimate stream is incomplete.
            waiting = min(self.pending) if self.pending else None
            self.get_logger().error(
                f"gave up {self.DRAIN:.1f} s after the last sample: estimated up to sample {self.last_k} of "
                f"the run's {self.final}" + (f"; sample {waiting} waits for the command of sample {waiting - 1}"
                                            if waiting is not None else "; the later samples never came"))
            self.exit_code = 1 if self.lockstep else 0    # real time may lose a sample by design
            self.done = True

    def on_exit(self):
        from rclpy.duration import Duration
        acked = self.pub.wait_for_all_acked(Duration(seconds=5.0))
        self.get_logger().info(f"published the estimates up to sample {self.last_k}"
                               + ("" if acked else "; not every reader acknowledged them within 5 s"))


def main(args=None):
    raise SystemExit(run(ObserverNode, OBSERVER_NODE, args))


if __name__ == "__main__":
    main()
