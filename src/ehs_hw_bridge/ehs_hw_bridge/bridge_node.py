"""Hardware bridge node: the pump bench over CAN, with the sim plant node's topics.

    ros2 run ehs_hw_bridge bridge_node --ros-args --params-file config/scenarios/hw_ch6a_esmobc.yaml

It publishes ``ehs/sensor_state`` (one per encoder frame, pressures from the latest
Pressures frame) and turns ``ehs/command`` (pump speed, rad/s) into MotorCommand
frames, so the controller and observers cannot tell it from ``plant_node``.

Lifecycle (rclpy LifecycleNode, as ros2_control's hardware components): configure
opens the bus; activate enables output; deactivate, cleanup and shutdown send stop.
With ``autostart`` (default) it configures and activates itself at start.

Safety (ehs_hw_bridge.core): command watchdog, sensor timeout, angle limits, pressure
limit, the ``~/estop`` service; ``~/reset`` clears a latched fault. Every fault is on
/diagnostics with its cause, and the motor is stopped on every exit path, SIGINT and
SIGTERM included. Bad frames are counted (diagnostics) and ignored.

With ``emulator.enabled`` the bench emulator runs in this process on the virtual bus
(plant "hw-emulated"): in lockstep it ends the run like the sim plant (ehs/run_done).
"""
from __future__ import annotations

import threading
import time

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_msgs.msg import UInt64
from std_srvs.srv import Trigger

from ehs_msgs.msg import ActuatorCommand, SensorState
from ehs_ros import convert, diag, topics
from ehs_ros.params import ParamBinder
from ehs_ros.runner import run

from .config import bridge_config, bridge_specs
from .core import ACTIVE, FAULT, BridgeCore
from .protocol import Codec, open_bus


class BridgeNode(LifecycleNode):
    TICK = 0.002    # s: watchdog / heartbeat period

    def __init__(self, name: str = "ehs_bridge"):
        super().__init__(name)
        self.binder = ParamBinder(self, bridge_config, bridge_specs)
        self.cfg = cfg = self.binder.config
        self.codec = Codec(cfg.can)
        self.core = BridgeCore(cfg.bridge, self.codec)
        self.lock = threading.Lock()
        self.log_lock = threading.Lock()     # python-can writers are not thread-safe
        self.lockstep = cfg.run.mode == "lockstep"
        self.dt = cfg.run.dt
        self.bus = None
        self.logger_can = None
        self.done = False
        self.exit_code = 0
        self._stop = threading.Event()
        self._threads = []
        self.emu_thread = None
        self.sent_stop = 0
        self.pub_sensor = self.create_publisher(SensorState, topics.SENSOR_STATE, topics.LOOP_PUB)
        self.pub_done = self.create_publisher(UInt64, topics.RUN_DONE, topics.LATCHED)
        self.pub_diag = self.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(ActuatorCommand, topics.COMMAND, self.on_command, topics.LOOP)
        self.create_service(Trigger, "~/estop", self.on_estop)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.create_timer(1.0, self.publish_diagnostics)
        self.last_fault_logged = ""
        self.active = False

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self):
        if self.cfg.autostart:
            self.trigger_configure()
            if self.bus is not None:          # configure failed: the error is logged, the node exits 2
                self.trigger_activate()

    def on_configure(self, state):
        import can
        c = self.cfg.can
        try:
            self.bus = open_bus(c)
        except Exception as e:  # noqa: BLE001 - python-can raises per-interface errors
            self.get_logger().error(f"cannot open CAN {c.interface}:{c.channel}: {e}")
            self.exit_code = 2
            self.done = True
            return TransitionCallbackReturn.FAILURE
        if c.log_file:
            self.logger_can = can.Logger(c.log_file)
        if self.cfg.emulator.enabled:
            self._start_emulator()
        for target in (self._reader, self._ticker):
            th = threading.Thread(target=target, daemon=True)
            th.start()
            self._threads.append(th)
        self.get_logger().info(f"CAN {c.interface}:{c.channel} open; output disabled until activate")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        with self.lock:
            try:
                self.core.activate(time.monotonic())
            except RuntimeError as e:
                self.get_logger().error(str(e))
                return TransitionCallbackReturn.FAILURE
        self.active = True
        self.get_logger().info("output enabled")
        return super().on_activate(state)

    def on_deactivate(self, state):
        self.active = False
        with self.lock:
            self._send(self.core.deactivate())
        self.get_logger().info("output disabled: motor stopped")
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._shutdown_bus()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._shutdown_bus()
        return TransitionCallbackReturn.SUCCESS

    # --- bus ------------------------------------------------------------------------------------
    def _send(self, frame):
        if frame is None or self.bus is None:
            return
        import can
        arb_id, data = frame
        m = can.Message(arbitration_id=arb_id, data=data, is_extended_id=False, timestamp=time.time())
        try:
            self.bus.send(m)
            if self.logger_can is not None:
                with self.log_lock:
                    self.logger_can.on_message_received(m)
            if self.core.is_stop(frame):
                self.sent_stop += 1
        except Exception as e:  # noqa: BLE001 - a bus error must stop the motor, not the node
            with self.lock:
                self.core.trip(f"CAN send failed: {e}", time.monotonic())

    def _reader(self):
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.005)
            except Exception as e:  # noqa: BLE001
                with self.lock:
                    self._send(self.core.trip(f"CAN receive failed: {e}", time.monotonic()))
                time.sleep(0.01)
                continue
            if msg is None:
                continue
            if self.logger_can is not None:
                with self.log_lock:
                    self.logger_can.on_message_received(msg)
            now = time.monotonic()
            with self.lock:
                m, frames = self.core.on_frame(msg.arbitration_id, bytes(msg.data), now)
                for f in frames:
                    self._send(f)
            if m is not None:
                out = convert.sensor_msg(m)
                if self.lockstep:
                    out.header.stamp = convert.stamp(m.k * self.dt)
                else:
                    out.header.stamp = self.get_clock().now().to_msg()
                out.angle_valid = True
                self.pub_sensor.publish(out)

    def _ticker(self):
        while not self._stop.is_set():
            with self.lock:
                for f in self.core.tick(time.monotonic()):
                    self._send(f)
            if self.core.state == FAULT and self.core.fault != self.last_fault_logged:
                self.last_fault_logged = self.core.fault
                self.get_logger().error(f"motor stopped: {self.core.fault}")
            time.sleep(self.TICK)

    def _start_emulator(self):
        import can

        from ehs_core.config import find_config, load_scenario

        from .emulator import EmulatorCore, run_bus
        scn = load_scenario(str(find_config(self.cfg.emulator.scenario)))
        core = EmulatorCore(scn.plant, self.codec, self.cfg.bridge.md03, self.cfg.bridge.transmitter)
        ebus = can.Bus(interface="virtual", channel=self.cfg.can.channel, receive_own_messages=False)

        def body():
            need = self.cfg.emulator.wait_for_subscribers
            while not self._stop.is_set() and self.pub_sensor.get_subscription_count() < need:
                time.sleep(0.01)
            time.sleep(0.5)                 # let the graph connect, like the sim plant's settle time
            try:
                k = run_bus(core, ebus, scn.plant.run.n_samples, scn.plant.run.dt, self.lockstep, self._stop)
            finally:
                ebus.shutdown()
            if self.lockstep and k >= scn.plant.run.n_samples:
                time.sleep(0.05)
                msg = UInt64()
                msg.data = k
                self.pub_done.publish(msg)
                self.get_logger().info(f"emulated run ended at sample {k}")
                self.done = True
        self.emu_thread = threading.Thread(target=body, daemon=True)
        self.emu_thread.start()

    # --- ROS side -------------------------------------------------------------------------------
    def on_command(self, msg: ActuatorCommand):
        with self.lock:
            frame, _sat = self.core.command(msg.value, time.monotonic(), msg.sample if self.lockstep else None)
            self._send(frame)

    def on_estop(self, _req, resp):
        with self.lock:
            self._send(self.core.trip("e-stop service", time.monotonic()))
        resp.success = True
        resp.message = "motor stopped (latched; ~/reset to clear)"
        return resp

    def on_reset(self, _req, resp):
        with self.lock:
            was = self.core.reset()
            if self.active:
                self.core.activate(time.monotonic())
        resp.success = True
        resp.message = f"cleared: {was}" if was else "no latched fault"
        return resp

    def publish_diagnostics(self):
        c = self.core
        level = diag.ERROR if c.state == FAULT else (diag.OK if c.state == ACTIVE else diag.WARN)
        vals = {"state": c.state, "fault": c.fault, "sample": max(c.k, 0), "frames_in": c.frames_in,
                "stop_frames_sent": self.sent_stop,
                **{f"bad_{k}": v for k, v in c.bad.items()}}
        vals.update({f"md03_{k}": v for k, v in c.status.items()})
        st = diag.status(f"{self.get_name()}: bridge", f"{self.cfg.can.interface}:{self.cfg.can.channel}", level,
                         c.fault or c.state, vals)
        self.pub_diag.publish(diag.array(self.get_clock().now().to_msg(), st))

    def _shutdown_bus(self):
        if self.bus is None:
            return
        with self.lock:
            self.core.state = "inactive" if self.core.state != FAULT else FAULT
            for _ in range(3):              # stop, said three times: a lost frame must not leave it running
                self._send(self.core.stop_frame())
        self._stop.set()
        for th in self._threads:
            th.join(timeout=1.0)
        if self.emu_thread is not None:
            self.emu_thread.join(timeout=1.0)
        if self.logger_can is not None:
            self.logger_can.stop()
            self.logger_can = None
        self.bus.shutdown()
        self.bus = None

    def on_exit(self):
        """Every exit path: the motor is stopped before the bus closes."""
        self.publish_diagnostics()
        self._shutdown_bus()
        self.get_logger().info(f"bridge stopped ({self.core.state}{': ' + self.core.fault if self.core.fault else ''}); "
                               f"{self.core.frames_in} frames in, bad {self.core.bad}, last sample {self.core.k}")


def main(args=None):
    raise SystemExit(run(BridgeNode, "ehs_bridge", args))


if __name__ == "__main__":
    main()
