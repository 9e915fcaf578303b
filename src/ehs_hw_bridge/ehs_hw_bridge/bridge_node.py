"""Hardware bridge node: the pump bench over CAN, with the sim plant node's topics.

    ros2 run ehs_hw_bridge bridge_node --ros-args --params-file config/scenarios/bench_ch6a_esmobc.yaml

It publishes ``ehs/sensor_state`` (one per complete sample of the board: EncoderCounts, then
Pressures) and turns ``ehs/command`` (pump speed, rad/s) into MotorCommand frames, so the
controller and observers cannot tell it from ``plant_node``.

Lifecycle (rclpy LifecycleNode, as ros2_control's hardware components): configure opens the
bus; activate enables output; deactivate, cleanup and shutdown send stop.  With ``autostart``
(default) it configures and activates itself at start.

Safety (ehs_hw_bridge.core): command watchdog, sensor timeout, angle limits, pressure limit,
the board's own faults and reboots, the ``~/estop`` service; ``~/reset`` clears a latched fault.
After a reboot of the board (its encoder counter restarted at 0) the output stays disabled until
``~/home`` has run the homing move and found the encoder's index (``homing.*``).  Every fault is logged when it
latches and is on /diagnostics with its cause, and the motor is stopped on every exit path,
SIGINT and SIGTERM included.  Bad frames are counted (diagnostics) and ignored.

The bus side is :class:`~ehs_hw_bridge.bridge_io.BridgeIO` in both drives: standalone, a reader
thread calls its ``read`` and the command callback its ``write``; in the composed real-time
loop (ehs_bringup.rt_loop, ``composed=True``) the loop calls :meth:`read` and :meth:`write` of
this node itself (a sampled :class:`ehs_runtime.rt.LoopIO`).  The services, the lifecycle and
the safe exit are this class's in both.

With ``emulator.enabled`` the bench emulator runs in this process on the virtual bus (plant
"hw-emulated"): in lockstep it ends the run like the sim plant (ehs/run_done).
"""
from __future__ import annotations

import dataclasses
import threading
import time

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_msgs.msg import UInt64
from std_srvs.srv import Trigger

from ehs_msgs.msg import ActuatorCommand, ActuatorStatus, SensorState
from ehs_ros import diag, topics
from ehs_ros.node import EhsNode
from ehs_ros.rclpy_compat import lifecycle_state
from ehs_ros.param_binder import ParamBinder
from ehs_ros.runner import run
from ehs_ros.wire import CommandWire, SensorWire
from ehs_runtime.scenario import BRIDGE_NODE, load_scenario

from .bridge_config import bridge_config, bridge_specs
from .bridge_io import BridgeIO
from .core import ACTIVE, FAULT, HOMING, INACTIVE

# the homing move is the bridge's own: to the controller the actuator is not active (it holds)
STATUS = {INACTIVE: ActuatorStatus.INACTIVE, ACTIVE: ActuatorStatus.ACTIVE, HOMING: ActuatorStatus.INACTIVE,
          FAULT: ActuatorStatus.FAULT}
from .emulator import start_emulator
from .protocol import Codec, open_bus


class BridgeNode(EhsNode, LifecycleNode):
    clocked = False           # as a LoopIO: the board's samples clock the composed loop

    def __init__(self, name: str = BRIDGE_NODE, composed: bool = False, n_samples: int | None = None,
                 **node_options):
        super().__init__(name, **node_options)
        self.binder = ParamBinder(self, bridge_config, bridge_specs)
        self.cfg = cfg = self.binder.config
        self.codec = Codec(cfg.can)
        self.composed = composed
        self.lockstep = cfg.run.mode == "lockstep" and not composed
        self.dt = cfg.run.dt
        self.n_samples = n_samples if n_samples is not None else cfg.run.n_samples
        self.io: BridgeIO | None = None
        self._stop = threading.Event()
        self._reader_thread = None
        self.emu_thread = None
        self._end_after = None        # lockstep with a board process: the last sample, once it is out
        self.reset_hooks = []                # more latches the ~/reset service clears (the composed loop's)
        self.state_hooks = []                # called with (running, reason) when the actuator starts/stops
        self._wire = SensorWire()        # samples go out as CDR bytes (ehs_ros.wire): no message objects
        self.pub_sensor = self.create_publisher(SensorState, topics.SENSOR_STATE, topics.LOOP_PUB)
        self.pub_done = self.create_publisher(UInt64, topics.RUN_DONE, topics.LATCHED)
        self.pub_diag = self.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.pub_status = self.create_publisher(ActuatorStatus, topics.ACTUATOR_STATUS, topics.LATCHED)
        self._status_sent = None
        self._homing_said = ""
        self._transition = threading.RLock()     # lifecycle transitions: supervise() and ~/reset
        if not composed:
            self.create_subscription(ActuatorCommand, topics.COMMAND, self.on_command, topics.LOOP, raw=True)
        self.estop_service = None
        if composed:
            # the composed loop spins the executor only in a tick's slack (every spin_every ticks, at the latest
            # ten times that): the e-stop has a thread of its own and stops the motor when its request is taken
            from ehs_ros.direct_service import DirectService
            self.estop_service = DirectService(self, Trigger, "~/estop", self.on_estop)
        else:
            self.create_service(Trigger, "~/estop", self.on_estop)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.create_service(Trigger, "~/home", self.on_home)
        self.create_timer(1.0, self.publish_diagnostics)
        if not composed:
            # composed, the loop calls supervise() at every spin of its executor (50 Hz at spin_every 20): a
            # timer would take one of the executor's events per slot itself, and the services' requests
            # queued behind it (issue 31: ~150 timer firings a second wanted, 50 events served)
            self.create_timer(0.02, self.supervise)
        self.active = False

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self):
        if self.cfg.autostart:
            self.trigger_configure()
            if self.io is not None:           # configure failed: the error is logged, the node exits 2
                self.trigger_activate()

    def on_configure(self, state):
        import can
        c = self.cfg.can
        try:
            bus = open_bus(c)
        except Exception as e:  # noqa: BLE001 - python-can raises per-interface errors
            self.get_logger().error(f"cannot open CAN {c.interface}:{c.channel}: {e}")
            self.exit_code = 2
            self.done = True
            return TransitionCallbackReturn.FAILURE
        log = can.Logger(c.log_file) if c.log_file else None
        self.io = BridgeIO(self.cfg.bridge, self.codec, bus, self.dt, can_log=log)
        # lockstep with a board process of its own (bench_emulator, firmware/sim_board): that board runs on
        # the run's clock, so the PC's heartbeats go with the answers to its samples only (deterministic runs)
        self.io.core.lockstep = self.lockstep and not self.cfg.emulator.enabled
        # lockstep with either board: its frames come at the run's pace, its watchdogs judged on that clock
        self.io.core.sample_clock = self.lockstep
        self.io.on_fault = self._on_fault
        if self.cfg.emulator.enabled:
            self._start_emulator()
        if not self.composed:
            self._reader_thread = threading.Thread(target=self._reader, name="bridge-reader", daemon=True)
            self._reader_thread.start()
        self.get_logger().info(f"CAN {c.interface}:{c.channel} open; output disabled until activate")
        return TransitionCallbackReturn.SUCCESS

    def _on_fault(self, reason: str) -> None:
        self.get_logger().error(f"motor stopped: {reason}")
        self._event("fault", reason)

    def on_activate(self, state):
        try:
            self.io.activate()
        except RuntimeError as e:
            self.get_logger().error(str(e))
            return TransitionCallbackReturn.FAILURE
        self.active = True
        self.get_logger().info("output enabled")
        return super().on_activate(state)

    def on_deactivate(self, state):
        faulted = self.io.core.state == FAULT
        self.active = self.active and faulted    # a fault's deactivation is re-activated by ~/reset
        self.io.deactivate()
        self.get_logger().info(f"output disabled: motor stopped{' (latched fault: ' + self.io.core.fault + ')' if faulted else ''}")
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def _start_emulator(self):
        e = self.cfg.emulator
        # the emulated rig is the scenario file's ehs_plant section; the run (duration, dt, mode) is
        # this node's own run.*, with every override it was started with: one source of truth
        plant = dataclasses.replace(load_scenario(e.scenario).plant, run=self.cfg.run)
        if self.lockstep:
            def ready():
                return self.pub_sensor.get_subscription_count() >= e.wait_for_subscribers

            def done(k):
                if k >= self.n_samples:
                    time.sleep(0.05)
                    self._end_run(k, "emulated run")
            n = self.n_samples
        else:
            ready = done = None
            n = self.n_samples + 1000            # the board streams on while the loop stops
        # the emulated rig's truth: emulator.rig_* (its defaults are the bridge's default calibration)
        self.emu_thread, _core = start_emulator(plant, self.codec, e.rig_md03(self.cfg.bridge.md03),
                                                self.cfg.bridge.transmitter, self.cfg.can.channel, n, self.dt,
                                                self.lockstep, self._stop, ready, done,
                                                encoder=e.rig_encoder(self.cfg.bridge.encoder),
                                                p_offsets=(e.rig_p1_offset, e.rig_p2_offset),
                                                index_angle=e.rig_index_angle,
                                                timed_faults=e.fault_schedule(), currents=e.rig_currents(),
                                                cfg=e.board_config())
        self.get_logger().info(f"bench emulator on the virtual bus '{self.cfg.can.channel}' (plant of "
                               f"{e.scenario}), {'lockstep' if self.lockstep else 'real time'}")

    # --- the loop's I/O (composed: called by the loop's thread) --------------------------------
    @property
    def arrival(self):
        return self.io.arrival

    def read(self, deadline: float):
        self._apply_pending()
        return self.io.read(deadline)

    def write(self, u: float, m) -> None:
        self.io.write(u, m)

    def flush(self) -> int:
        return self.io.flush()

    def status(self) -> dict:
        return self.io.status()

    def telemetry_publishers(self) -> list:
        """The per-sample topics of this node (no ground truth on a bench)."""
        return [self.pub_sensor]

    def publish_telemetry(self, m) -> None:
        """The sample as ``ehs/sensor_state`` (stamped with its sample time k dt)."""
        if not self.composed or self.pub_sensor.get_subscription_count():
            self.pub_sensor.publish(self._wire.encode(m, m.t))

    # --- the standalone node ---------------------------------------------------------------------
    def _apply_pending(self) -> None:
        pending = self.binder.take_pending()
        if pending is not None:                  # validated; the safety limits apply from the next frame
            self.cfg = pending
            self.io.apply(pending.bridge)
            self.get_logger().info("parameters updated")

    def _reader(self):
        io = self.io
        while not self._stop.is_set() and not io.closed:
            self._apply_pending()
            m = io.read(time.monotonic() + 0.05)
            if m is None:
                continue
            # real time: stamped with the PC's clock
            stamp = m.t if self.lockstep else self.get_clock().now().nanoseconds * 1e-9
            self.pub_sensor.publish(self._wire.encode(m, stamp))
            if self.lockstep and not self.cfg.emulator.enabled and m.k >= self.n_samples:
                # lockstep with a board of its own (a bench_emulator or firmware/sim_board process):
                # the last sample is out; once it is answered the run is over, as the sim plant's
                self._end_after = m.k

    def _end_run(self, k: int, what: str) -> None:
        if self.io is not None:
            self.io.run_over = True
        msg = UInt64()
        msg.data = k
        self.pub_done.publish(msg)
        self.get_logger().info(f"{what} ended at sample {k}")
        self.done = True

    def on_command(self, raw: bytes):
        """One ActuatorCommand, as CDR bytes (a raw subscription: ehs_ros.wire decodes it)."""
        if self.io is not None:
            sample, _stamp, mode, value, _sat, _safe, _reason = CommandWire.decode(raw)
            self.io.write(value, None, sample if self.lockstep else None,
                          pump_speed=mode == ActuatorCommand.MODE_PUMP_SPEED)
            if self._end_after is not None and sample >= self._end_after and not self.done:
                self._end_run(sample, "lockstep run")

    def supervise(self):
        """50 Hz, on the executor's thread: the lifecycle follows the core (a latched fault leaves
        'active'), ehs/actuator_status says so, and a second command publisher stops the pump."""
        io = self.io
        if io is None or io.closed:
            return
        with self._transition:
            # the state is read under the lock: read before it, a ~/reset that ran in between (it holds
            # the lock) left a stale FAULT here, the deactivation found no fault and the bridge stayed
            # inactive for good ("reset: no latched fault" at every reset after; CI, bench-safety)
            state = io.core.state
            if state == FAULT and lifecycle_state(self) == "active":
                self.trigger_deactivate()        # `ros2 lifecycle get /ehs_bridge` says inactive during a latch
        if not self.composed and state == ACTIVE:
            pubs = self.get_publishers_info_by_topic(topics.COMMAND)
            if len(pubs) > 1:
                names = ", ".join(sorted(f"{p.node_namespace.rstrip('/')}/{p.node_name}" for p in pubs))
                io.estop(f"{len(pubs)} nodes publish on {topics.COMMAND} ({names}): one controller per pump")
        self.publish_status()

    def publish_status(self, force: bool = False) -> None:
        io = self.io
        if io.core.homing_result and io.core.homing_result != self._homing_said:
            self._homing_said = io.core.homing_result
            (self.get_logger().info if io.core.homed else self.get_logger().error)(io.core.homing_result)
            self._event("homing", io.core.homing_result)
        key = (io.core.state, io.core.fault)
        if key == self._status_sent and not force:
            return
        running = io.core.state == ACTIVE
        for hook in self.state_hooks:
            hook(running, f"bridge: {io.core.fault or io.core.state}")
        self._status_sent = key
        msg = ActuatorStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.state, msg.source, msg.fault, msg.sample = STATUS[io.core.state], "bridge", io.core.fault, max(io.core.k, 0)
        self.pub_status.publish(msg)

    def on_estop(self, _req, resp):
        if self.io is None:
            resp.success, resp.message = False, "the bus is not open (configure first): nothing to stop"
            return resp
        self.io.estop("e-stop service")
        t = self.estop_service.last_take_s if self.estop_service is not None else None
        after = f", {1e3 * (time.monotonic() - t):.2f} ms after the request was taken" if t is not None else ""
        self.get_logger().error(f"e-stop service: motor stopped{after} (latched; ~/reset clears it)")
        resp.success = True
        resp.message = "motor stopped (latched; ~/reset to clear)"
        return resp

    def on_home(self, _req, resp):
        """Start the homing move (the output must be disabled, no fault latched: ~/reset first); it runs
        on the bridge's reader (one command a sample) and ends inactive with the zero found, or with a
        latched fault.  The reply says it started; the result is logged, on /diagnostics and in
        ehs/actuator_status."""
        with self._transition:
            try:
                if self.io is None:
                    raise RuntimeError("the bus is not open (configure first)")
                self.io.home()
            except RuntimeError as e:
                resp.success, resp.message = False, f"homing not started: {e}"
            else:
                h = self.cfg.bridge.homing
                resp.success = True
                resp.message = (f"homing started: pump at {h.speed:g} rad/s until the encoder's index, within "
                                f"{h.window:g} rad and {h.timeout:g} s; then ~/reset enables the output")
        self.get_logger().info(resp.message)
        self.publish_status(force=True)
        return resp

    def on_reset(self, _req, resp):
        """Clear the latched fault and enable the output again - or say why not: a cause still present
        refuses the reset (the fault stays latched, the reply names both); a board fault clears through the
        bridge's idle state (the board re-arms when its cause is gone: given 0.3 s here); after a board
        reboot the output stays disabled until the homing move (~/home).  The controller's guard is
        re-armed with it (it hears ehs/actuator_status go from FAULT to ACTIVE)."""
        with self._transition:                   # not while supervise() deactivates (another thread)
            fault = self.io.core.fault
            was, still, refused = self.io.reset(activate=False, board_wait=0.3 if not self.composed else 0.0)
            if refused:
                resp.success = False
                resp.message = (f"refused: '{fault}' stays latched; its cause is still present: "
                                f"{'; '.join(still)}")
                self._event("reset refused", resp.message)
                self.get_logger().error(f"reset: {resp.message}")
                return resp
            cleared = "; ".join(c for c in [was] + [hook() for hook in self.reset_hooks] if c)
            if not still and self.active:
                if lifecycle_state(self) == "active":
                    self.io.activate()           # the fault was cleared before the lifecycle left active
                elif lifecycle_state(self) == "inactive":
                    self.trigger_activate()      # on_activate enables the output (with the re-arm ramp)
                if self.io.core.state != ACTIVE:
                    still = [f"the output could not be enabled (lifecycle {lifecycle_state(self)})"]
        resp.success = not still
        resp.message = (f"cleared: {cleared}" if cleared else "no latched fault") + \
            (f"; the output stays disabled: {'; '.join(still)}" if still else "; the output is enabled (re-arm ramp)")
        self._event("reset", resp.message)
        self.get_logger().info(f"reset: {resp.message}")
        self.publish_status(force=True)
        return resp

    def _event(self, what: str, text: str) -> None:
        """A fault, reset, re-arm or homing result, on /diagnostics at once (so a bag of the run holds it,
        not only the next 1-Hz summary)."""
        c = self.io.core
        level = diag.ERROR if c.state == FAULT else (diag.OK if c.state == ACTIVE else diag.WARN)
        st = diag.status(f"{self.get_name()}: bridge event", what, level, text, {"state": c.state, "fault": c.fault})
        self.pub_diag.publish(diag.array(self.get_clock().now().to_msg(), st))

    def publish_diagnostics(self):
        if self.io is None:
            return
        c = self.io.core
        level = diag.ERROR if c.state == FAULT else (diag.OK if c.state == ACTIVE else diag.WARN)
        vals = dict(self.io.status())
        vals.update({f"md03_{k}": v for k, v in c.status.items()})
        st = diag.status(f"{self.get_name()}: bridge", f"{self.cfg.can.interface}:{self.cfg.can.channel}", level,
                         c.fault or c.state, vals)
        self.pub_diag.publish(diag.array(self.get_clock().now().to_msg(), st))

    def _close(self):
        """Stop (three times), then close the bus; the reader and the emulator end."""
        if self.io is None:
            return
        self.io.close()
        self._stop.set()
        for th in (self._reader_thread, self.emu_thread):
            if th is not None:
                th.join(timeout=1.0)

    def destroy_node(self):
        """The reader thread publishes: it ends (and the motor is stopped) before the publishers go."""
        self._close()
        if self.estop_service is not None:
            self.estop_service.destroy()
            self.estop_service = None
        super().destroy_node()

    def latched_fault(self) -> str:
        """The core's latched fault, when the bridge ended in it (exit code 4)."""
        return self.io.core.fault if self.io is not None and self.io.core.state == FAULT else ""

    def on_exit(self):
        """Every exit path: the motor is stopped before the bus closes."""
        self.publish_diagnostics()
        self._close()
        if self.io is not None:
            s = self.io.status()
            self.get_logger().info(f"bridge stopped ({s['state']}{': ' + s['fault'] if s['fault'] else ''}); "
                                   f"{s['frames_in']} frames in, {s['frames_sent']} sent, {s['stop_frames_sent']} "
                                   f"stop frames, bad {self.io.core.bad}, last sample {self.io.core.k}")


def main(args=None):
    raise SystemExit(run(BridgeNode, BRIDGE_NODE, args))


if __name__ == "__main__":
    main()
