"""Controller node: one controller (and its observer) selected by YAML.

    ros2 run ehs_controllers controller_node --ros-args --params-file SCENARIO.yaml

Subscribes ``ehs/sensor_state``; for every new sample it calls :meth:`ControllerNode.step`
(the control stack: guard -> observer -> controller -> saturation) and publishes
``ehs/command`` (valve voltage or pump speed, chosen by the model), ``ehs/controller_state``
and ``ehs/estimate/<observer>``.

The same class is the controller of the composed real-time loop (ehs_bringup.rt_loop): there
the loop calls :meth:`step` directly with each sample and :meth:`publish_telemetry` after the
command went out (``composed=True``: no sensor subscription).  So a parameter change, a fault
and the safe exit behave the same in both.

Safety: bad samples (NaN, invalid, out of range, stale) give the safe value with the reason on
the command, on ``ehs/controller_state`` and on /diagnostics.  The node sends the safe value
once more when it stops, on SIGINT/SIGTERM too.  ``~/reset`` (std_srvs/Trigger) clears a
latched fault.  A ``ros2 param set`` that validates is applied at the next sample
(:meth:`ehs_runtime.stack.ControlStack.apply`).
"""
from __future__ import annotations

import math
import time

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import UInt64
from std_srvs.srv import Trigger

from ehs_core.schema import controller_config, controller_specs
from ehs_core.signals import Reference, safe_command
from ehs_msgs.msg import ActuatorCommand, ActuatorStatus, ControllerState, SensorState, StateEstimate
from ehs_ros import convert, diag, topics
from ehs_ros.node import EhsNode
from ehs_ros.param_binder import ParamBinder
from ehs_ros.runner import run
from ehs_ros.wire import CommandWire, SensorWire
from ehs_runtime.scenario import CONTROLLER_NODE
from ehs_runtime.stack import ControlStack, StackOutput


class ControllerNode(EhsNode, Node):
    def __init__(self, name: str = CONTROLLER_NODE, composed: bool = False, **node_options):
        super().__init__(name, **node_options)
        self.binder = ParamBinder(self, controller_config, controller_specs)
        self.cfg = cfg = self.binder.config
        self.stack = ControlStack(cfg)
        self.mode = cfg.input_kind
        self.lockstep = cfg.run.mode == "lockstep"
        self.dt = cfg.run.dt
        self.last_k = None
        self.last_cmd_msg = None
        self.faults = 0
        self.samples = 0
        self.last_reason = ""
        self.t0_stamp = None
        self.faults_logged = 0
        self._actuator_faulted = False  # the actuator reported FAULT: its next ACTIVE clears the guard's latch
        self.last_arrival = None        # monotonic time of the last sample (real time: the sensor timeout)
        self.silent = False
        self._log = []                  # (level, text) of this sample, written after its command
        self._mode_code = convert.MODES[self.mode]
        self._state_msg = ControllerState()      # telemetry, refilled too
        self.pub_cmd = self.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP_PUB)
        self.pub_state = self.create_publisher(ControllerState, topics.CONTROLLER_STATE, topics.TELEMETRY)
        self.pub_est = None
        if cfg.observer_type != "none":
            self.pub_est = self.create_publisher(StateEstimate, f"{topics.ESTIMATE}/{cfg.observer_type}",
                                                 topics.TELEMETRY)
        self.pub_diag = self.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, 10)
        if not composed:
            # taken on the runner's main thread (ehs_ros.loopsub); on_reset shares loop_lock
            self.sub_sensor = self.create_loop_subscription(SensorState, topics.SENSOR_STATE, self.on_sensor,
                                                            topics.LOOP, raw=True)
            self.create_subscription(UInt64, topics.RUN_DONE, self.on_done, topics.LATCHED)
            # the actuator's own state (bridge, real-time sim): hold and freeze while it is stopped
            self.create_subscription(ActuatorStatus, topics.ACTUATOR_STATUS, self.on_actuator_status, topics.LATCHED)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.create_timer(1.0, self.publish_diagnostics)
        if not self.lockstep and not composed:
            self.create_timer(0.01, self.check_sensor_stream)      # composed: the loop calls it at each spin
        self.get_logger().info(f"{cfg.controller_type} on {cfg.nominal.type} ({cfg.nominal.param_set}), "
                               f"observer {cfg.observer_type}, output {self.mode} |u| <= {cfg.output_limit:g}")

    # --- the loop's step (the standalone node and the composed loop) ---------------------------
    def step(self, m, age: float | None = None) -> StackOutput:
        """One sample through the stack, after applying an accepted parameter change."""
        self.flush_log()                                 # the previous sample's, if its caller did not
        pending = self.binder.take_pending()
        if pending is not None:                          # validated; applied between two samples
            self.cfg = pending
            self.stack.apply(pending)
            self._say("info", "parameters updated")
        was_latched = self.stack.guard.latched
        out = self.stack.step(m, age)
        self._sample_arrived(m)
        if self.stack.guard.latched and not was_latched:
            self._say("error", f"latched: {self.stack.guard.latched} (~/reset clears it)")
        c = out.command
        if c.safe:
            self.faults += 1
            if not self.last_reason:        # first fault of a series: say why at once
                self._say("error", f"safe state: {c.reason}")
            self.last_reason = c.reason     # the rest: counted, summarised at 1 Hz (logging every
        elif self.last_reason:              # sample would slow the loop and bury the cause)
            self._say("warn", f"fresh data again after {self.faults - self.faults_logged} safe-state "
                              f"samples; last: {self.last_reason}")
            self.faults_logged = self.faults
            self.last_reason = ""
        return out

    def _say(self, level: str, text: str) -> None:
        """Log after the command is out: a log line costs ~0.5 ms (stderr and /rosout), which the
        safe command of a faulty sample must not wait for.  :meth:`flush_log` writes them."""
        self._log.append((level, text))

    def flush_log(self) -> None:
        """Write the log lines of the last sample (called once its command has gone out)."""
        if self._log:
            lines, self._log = self._log, []
            logger = self.get_logger()
            for level, text in lines:           # one call site per severity (rclpy requires it)
                if level == "error":
                    logger.error(text)
                elif level == "warn":
                    logger.warning(text)
                else:
                    logger.info(text)

    def publish_command(self, out: StackOutput, m) -> bytes:
        """The command as CDR bytes (ehs_ros.wire: no message object on the loop's path)."""
        cmd = CommandWire.command(out.command, m.k, m.t, self._mode_code)
        self.pub_cmd.publish(cmd)
        return cmd

    def publish_telemetry(self, out: StackOutput, m) -> None:
        """Controller state and estimate, built only for matched readers (DDS would drop them)."""
        if self.pub_state.get_subscription_count():
            self.pub_state.publish(convert.controller_state_msg(self.cfg.controller_type, m.k, out.reference,
                                                                out.command, self._state_msg))
        if self.pub_est is not None and self.pub_est.get_subscription_count():
            self.pub_est.publish(convert.estimate_msg(out.estimates[0], m.k, m.t))

    # --- the standalone node ---------------------------------------------------------------------
    def _sample_arrived(self, m) -> None:
        self.last_k = m.k
        self.samples += 1
        self.last_arrival = time.monotonic()
        if self.silent:
            self.silent = False
            self._say("warn", f"sensor samples again (sample {m.k})")

    def on_sensor(self, raw: bytes):
        """One SensorState, as CDR bytes (a raw loop subscription: ehs_ros.wire decodes it)."""
        k, stamp, *_ = fields = SensorWire.decode(raw)
        if self.last_k is not None and k == self.last_k and self.last_cmd_msg is not None:
            # a lockstep resend: answer it again without stepping - once the guard has checked it
            m = SensorWire.to_measurement(fields, k * self.dt if self.lockstep else 0.0)
            reason = self.stack.guard.check_resend(m)
            if reason:
                out = StackOutput(safe_command(self.stack.safe_value, math.nan, reason), Reference(m.t, math.nan),
                                  ())
                self.last_cmd_msg = self.publish_command(out, m)
                if not self.last_reason:
                    self.get_logger().error(f"safe state: {reason}")
                self.last_reason = reason
                self.flush_log()
                return
            self.pub_cmd.publish(self.last_cmd_msg)
            return
        if self.lockstep:
            m = SensorWire.to_measurement(fields, k * self.dt)     # canonical sample time t_k = k dt
            age = None
        else:
            # real time: samples carry the sensor's clock; the run starts at the first sample
            if self.t0_stamp is None:
                self.t0_stamp = stamp
            m = SensorWire.to_measurement(fields, stamp - self.t0_stamp)
            age = self.get_clock().now().nanoseconds * 1e-9 - stamp
        out = self.step(m, age)
        self.last_cmd_msg = self.publish_command(out, m)
        self.publish_telemetry(out, m)
        self.flush_log()

    def check_sensor_stream(self):
        """Real time: a sensor stream that stops is reported at once (the actuator's watchdog stops it)."""
        if self.last_arrival is None or self.silent or self.done:
            return
        gap = time.monotonic() - self.last_arrival
        if gap > self.stack.guard.p.sensor_timeout:
            self.silent = True
            self.get_logger().error(f"no sensor sample for {1e3 * gap:.0f} ms (last: sample {self.last_k}; "
                                    f"timeout {1e3 * self.stack.guard.p.sensor_timeout:.0f} ms)")
            self.publish_diagnostics()

    def on_actuator_status(self, msg: ActuatorStatus):
        """The actuator's state: hold while it is stopped; when it runs again after a fault (the operator's
        reset of the bridge or the sim plant), the guard's own latch is cleared with it - one operator
        action re-arms both (docs/safety.md, "Resetting"); a cause still present latches it again."""
        with self.loop_lock:
            if msg.state == ActuatorStatus.FAULT:
                self._actuator_faulted = True
            elif msg.state == ActuatorStatus.ACTIVE and self._actuator_faulted:
                self._actuator_faulted = False
                was = self.stack.guard.latched
                if was:
                    self.stack.guard.reset()
                    self.t0_stamp = None
                    self.last_reason = ""
                    self.get_logger().info(f"the actuator was reset ({msg.source}): the guard's latch cleared with "
                                           f"it: {was}")
            self.set_actuator_state(msg.state == ActuatorStatus.ACTIVE, f"{msg.source}: {msg.fault or 'inactive'}")

    def set_actuator_state(self, running: bool, reason: str = "") -> None:
        """The actuator runs (release) or has stopped (hold: safe output, integrators frozen)."""
        if running and self.stack.held:
            self.get_logger().info(f"actuator running again (was: {self.stack.held}): control resumes")
            self.stack.release()
        elif not running and self.stack.held != reason:
            self.get_logger().warn(f"actuator stopped ({reason}): safe output, integrators and observers frozen")
            self.stack.hold(reason)

    def on_done(self, msg: UInt64):
        self.get_logger().info(f"plant reports end of run at sample {msg.data}")
        self.done = True

    def on_reset(self, _req, resp):
        with self.loop_lock:
            return self._reset(resp)

    def _reset(self, resp):
        was = self.stack.guard.latched
        self.stack.reset()
        self.t0_stamp = None
        self.last_reason = ""
        resp.success = True
        resp.message = f"cleared: {was}" if was else "no latched fault"
        self.get_logger().info(f"reset: {resp.message}")
        return resp

    def publish_diagnostics(self):
        if self.last_reason and self.faults > self.faults_logged:
            self.get_logger().error(f"{self.faults - self.faults_logged} safe-state samples in the last "
                                    f"second; last: {self.last_reason}")
            self.faults_logged = self.faults
        latched = self.stack.guard.latched
        if latched or self.silent:
            level = diag.ERROR
        else:
            level = diag.WARN if (self.last_reason or self.stack.held) else diag.OK
        message = latched or ("no sensor samples" if self.silent else "") or self.last_reason or \
            (f"actuator stopped: {self.stack.held}" if self.stack.held else "ok")
        st = diag.status(f"{self.get_name()}: controller", self.cfg.controller_type, level, message,
                         {"samples": self.samples, "safe_state_samples": self.faults, "last_sample": self.last_k,
                          "actuator": self.stack.held or "running"})
        self.pub_diag.publish(diag.array(self.get_clock().now().to_msg(), st))

    def on_exit(self, reason: str = "controller stopped"):
        """Leave the actuator in its safe state: send the safe value once more."""
        c = safe_command(self.stack.safe_value, 0.0, reason)
        k = (self.last_k + 1) if self.last_k is not None else 0
        self.pub_cmd.publish(CommandWire.command(c, k, k * self.dt, self._mode_code))
        # deliver it (and the telemetry a recorder may still be draining) before the participant goes
        for pub in filter(None, (self.pub_cmd, self.pub_state, self.pub_est)):
            pub.wait_for_all_acked(Duration(seconds=2.0))


def main(args=None):
    raise SystemExit(run(ControllerNode, CONTROLLER_NODE, args))


if __name__ == "__main__":
    main()
