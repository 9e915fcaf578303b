"""The composed real-time loop: plant (sim) or CAN bridge + observer + controller in one process.

    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/ch6a_esmobc.yaml [-p ehs_rt:seconds:=60]
    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/hw_emulated_rt_ch6a_esmobc.yaml
    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/bench_ch6a_esmobc.yaml \
        -p ehs_rt:fifo_priority:=80 -p ehs_rt:cpu:=3                                  # the rig

The process holds the same node objects as the separate executables - ``PlantNode`` (or
``BridgeNode``) and ``ControllerNode`` - built with ``composed=True``, plus the ``ehs_rt`` node
with the loop's own parameters and timing diagnostics.  The ROS-free core
:class:`ehs_runtime.rt.RtLoop` owns the thread and the deadlines and calls, per tick:

    io_node.read -> controller_node.step -> io_node.write -> telemetry of both -> (every N) spin

so a gain change (``ros2 param set /ehs_controller ...``), an e-stop (``/ehs_bridge/estop``),
``~/reset`` and the safe exit are the nodes' own code in both.  Why one loop thread and no
executor thread (docs/realtime.md): a loop thread beside an executor thread loses 7-41 % of
its deadlines to the GIL, each DDS hop costs 100-200 us, and an executor wake-up costs
300-400 us of CPU; so the executor is spun from the loop, in the tick's slack.

``ehs_rt.source: sim`` - the sim plant, clocked by the loop's absolute 1 kHz deadlines;
``ehs_rt.source: bridge`` - the CAN bridge of the scenario's ``ehs_bridge`` section, clocked
by the board's samples.  After ``max_consecutive_misses`` missed ticks in a row the command
goes to its safe value and the fault latches (``/ehs_bridge/reset`` clears it on the bridge).
GC is frozen for the run; SCHED_FIFO and CPU affinity come from YAML and the loop warns when
the system does not permit them.  Fast DDS publishes synchronously (:func:`synchronous_publishing`).
"""
from __future__ import annotations

import os
import signal
import sys
import time

from ehs_ros.runner import EXIT_FAILED, EXIT_LATCHED, EXIT_OK
from ehs_runtime.rt import CpuLatencyRequest, RtLoop, RtParams, apply_rt

RT_NODE = "ehs_rt"


def synchronous_publishing() -> None:
    """Fast DDS writes in the publishing thread unless the user chose otherwise: with a reader of
    all four telemetry topics, asynchronous publishing (a hand-off to Fast DDS's writer thread per
    message) cost 43-44 % CPU and 1.9-4.8 % missed ticks here, synchronous 38-39 % and 0.2-0.3 %
    (5-s runs; docs/realtime.md).  Must run before rclpy.init."""
    os.environ.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")


class Composed:
    """The nodes of the composed process and the loop that drives them."""

    def __init__(self):
        from rclpy.node import Node

        from ehs_controllers.controller_node import ControllerNode
        from ehs_core.params import ConfigError, from_mapping, specs
        from ehs_ros import diag, topics
        from ehs_ros.param_binder import ParamBinder
        from ehs_ros.runner import make_executor, service_relay
        # before any service exists: an e-stop may come while the process is still being built
        self.loop: RtLoop | None = None
        self.estop_pending: tuple | None = None
        self.rt_node = Node(RT_NODE)
        shared = ("run", "model")          # the /** section reaches every node of the process
        self.rt_binder = ParamBinder(self.rt_node, lambda d: from_mapping(
            RtParams, {k: v for k, v in d.items() if k not in shared}, ""), lambda c: specs(RtParams, "", c))
        self.rt: RtParams = self.rt_binder.config
        self.ctrl = ControllerNode(composed=True)
        cc = self.ctrl.cfg
        self.dt = cc.run.dt
        self.n = int(round((self.rt.seconds or cc.run.duration) / self.dt))
        if self.rt.source == "sim" and self.rt.seconds > cc.run.duration + 0.5 * self.dt:
            # the sim plant's run ends at run.duration: past it the plant would hold its last sample and
            # the loop go on controlling a frozen plant (issue 36: 60 s on a 20-s scenario)
            raise ConfigError("ehs_rt.seconds", f"{self.rt.seconds:g} s is longer than the scenario's run.duration "
                                                f"({cc.run.duration:g} s), where the simulated plant ends; lengthen "
                                                f"the scenario (-p run.duration:={self.rt.seconds:.1f}) or leave "
                                                "seconds at 0")
        if self.rt.source == "bridge":
            if cc.input_kind != "pump_speed":
                raise ConfigError("ehs_rt.source", "the bridge drives the pump (EHA); this scenario's model is "
                                                   f"{cc.nominal.type} ({cc.input_kind})")
            from ehs_hw_bridge.bridge_node import BridgeNode
            self.io = BridgeNode(composed=True, n_samples=self.n)
        else:
            from ehs_plant_sim.plant_node import PlantNode
            self.io = PlantNode(composed=True)
        self.pub_diag = self.rt_node.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.estop_service = None
        if self.rt.source == "sim":
            # the sim plant has no e-stop of its own (the bridge has ~/estop and ~/reset): the loop's.  The
            # e-stop is served on a thread of its own (ehs_ros.direct_service), not in the tick's slack with
            # the executor: taken within a tick, not within spin_every ticks or ten times that (issue 36)
            from std_srvs.srv import Trigger

            from ehs_ros.direct_service import DirectService
            self.estop_service = DirectService(self.rt_node, Trigger, "~/estop", self.on_estop)
            self.rt_node.create_service(Trigger, "~/reset", self.on_reset)
        # every service of the three nodes (parameters, lifecycle, reset) off the executor, answered without
        # the GIL held through rmw: a stock CLI call cannot stall the loop (ehs_ros.service_relay)
        self.relay = service_relay(self.rt_node, self.io, self.ctrl)
        self.ex = make_executor()
        for node in (self.io, self.ctrl, self.rt_node):
            self.ex.add_node(node)
        self._diag = diag
        self.ring = None
        self.tap = None
        self._meta_written = False
        if self.rt.telemetry == "ring":
            self._open_ring()

    # --- telemetry through the shared-memory ring (ehs_runtime.telemetry, ehs_record.tap) ----------
    def _open_ring(self) -> None:
        """The ring, and the tap process that records / publishes it (started before the loop, so that
        the first tick costs nothing but its record)."""
        import subprocess

        from ehs_runtime.telemetry import MAX_LAYOUT, TelemetryRing
        name = f"ehs_rt_{os.getpid()}"
        self.ring = TelemetryRing.create(name, self.rt.ring_slots, MAX_LAYOUT)
        rt = self.rt
        args = [sys.executable, "-m", "ehs_record.tap", "--ros-args", "-p", f"ring:={name}",
                "-p", f"publish:={'true' if rt.tap_publish else 'false'}",
                "-p", f"publish_every:={rt.tap_publish_every}",
                "-p", f"batch:={rt.tap_batch}",
                "-p", f"wait_for_readers:={float(rt.tap_wait_for_readers)}",
                "-p", f"joint_state_every:={getattr(getattr(self.io, 'ls', None), 'joint_state_every', 1)}"]
        if rt.record:
            args += ["-p", f"out:={rt.record}", "-p", f"storage:={rt.record_storage}"]
            scn = _params_file(sys.argv)
            if scn:
                args += ["-p", f"scenario:={scn}"]
        self.tap = subprocess.Popen(args)
        self.rt_node.get_logger().info(f"telemetry ring {name} ({rt.ring_slots} records); tap pid {self.tap.pid}"
                                       + (f", recording {rt.record}" if rt.record else ""))

    def _truth(self, m):
        sim = getattr(self.io, "sim", None)
        if sim is None:
            return None
        truth = self.io.truth_at_read                 # the state at t_k (read() keeps it), not after write()
        return truth if truth is not None and truth.k == m.k else None

    def publish_ring(self, m, out, u) -> None:
        from ehs_runtime.telemetry import meta_for, pack
        ring = self.ring
        truth = self._truth(m)
        if not self._meta_written:
            sim = getattr(self.io, "sim", None)
            ring.set_meta(meta_for(out, truth if truth is not None else (sim.truth() if sim is not None else None),
                                   self.ctrl.cfg.controller_type, self.ctrl.mode, self.dt, self.ctrl.cfg.run.name))
            self._meta_written = True
        est = out.estimates[0] if out.estimates else None
        ring.write(pack(ring, m, out.reference, out.command, u, est, truth, time.time()))
        self.ctrl.flush_log()

    def close_ring(self, timeout: float = 30.0) -> dict:
        """End the stream; wait for the tap to drain it and close its bag."""
        if self.ring is None:
            return {}
        self.ring.close()
        out = {"tap_exit": None}
        tap, self.tap = self.tap, None
        if tap is not None:
            import resource
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t_end = time.monotonic() + timeout
            while tap.poll() is None and time.monotonic() < t_end:
                time.sleep(0.02)
            if tap.poll() is None:                                   # a stuck tap
                tap.terminate()
                tap.wait(timeout=5)
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)    # the tap is this process's only child
            out["tap_exit"] = tap.returncode
            out["tap_cpu_s"] = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
        self.ring.release()
        self.ring = None
        return out

    # the loop's hooks
    def publish(self, m, out, u) -> None:
        self.io.publish_telemetry(m)
        if self.ctrl.pub_cmd.get_subscription_count():
            self.ctrl.publish_command(out, m)
        self.ctrl.publish_telemetry(out, m)
        self.ctrl.flush_log()              # the controller's log lines, after the command went out

    def spin(self) -> None:
        """The executor's slot: the nodes' periodic checks, called here rather than by timers (each timer
        firing would take the slot's one event: 150 a second wanted, 50 served, the services' requests
        queued behind them - issue 31), then one event: a service request batch, a subscription, a 1-Hz
        diagnostics timer."""
        if self.rt.source == "bridge":
            self.io.supervise()
        if not self.ctrl.lockstep:
            self.ctrl.check_sensor_stream()
        self.ex.spin_once(timeout_sec=0.0)
        pending = self.rt_binder.take_pending()
        if pending is not None and self.loop is not None:
            self.loop.apply(pending)
            self.rt = pending
            self.rt_node.get_logger().info("parameters updated")

    def publish_diag(self, w: dict) -> None:
        diag = self._diag
        level = {"ok": diag.OK, "warn": diag.WARN, "error": diag.ERROR}[w["level"]]
        st = diag.status(f"{RT_NODE}: loop", f"composed ({self.rt.source})", level, w.get("latched") or w["level"],
                         {k: (f"{v:.1f}" if isinstance(v, float) else v) for k, v in w.items()})
        self.pub_diag.publish(diag.array(self.rt_node.get_clock().now().to_msg(), st))

    def on_trip(self, reason: str) -> None:
        where = "/ehs_rt/reset" if self.rt.source == "sim" else "the bridge's ~/reset"
        lat = self.loop.latch_latency_s if self.loop is not None and reason == self.ESTOP else None
        after = f"; the safe value written {1e3 * lat:.2f} ms after the request was taken" if lat is not None else ""
        self.rt_node.get_logger().error(f"loop latched: {reason} ({where} clears it){after}")
        self.ctrl.set_actuator_state(False, f"loop: {reason}")

    ESTOP = "e-stop service"

    def on_estop(self, _req, resp):
        """``/ehs_rt/estop`` (sim source), on the e-stop's own thread: the loop latches at its next tick
        (the safe value written, the controller holds) until ``/ehs_rt/reset``.  The tick writes, so the
        request cannot race the loop's own write; the time from the request to that write is logged."""
        t = self.estop_service.last_take_s if self.estop_service is not None else None
        resp.success = True
        if self.loop is None:
            # before the loop runs (the process is starting): it starts latched, at its safe value
            self.estop_pending = pending = (self.ESTOP, t if t is not None else time.monotonic())
            loop = self.loop
            if loop is not None:                   # the loop was built meanwhile: latch it directly
                loop.request_latch(*pending)
            resp.message = f"latched: {self.ESTOP}: the loop starts at its safe value and stays there until ~/reset"
        elif self.loop.latched:
            resp.message = f"latched already: {self.loop.latched}"
        else:
            self.loop.request_latch(self.ESTOP, t if t is not None else time.monotonic())
            resp.message = f"latched: {self.ESTOP}: output at its safe value from the next tick until ~/reset"
        return resp

    def on_reset(self, _req, resp):
        """``/ehs_rt/reset`` (sim source): clear the loop's latch (an e-stop, missed ticks) and the
        controller's guard in one call; the controller resumes."""
        resp.success = True
        pending, self.estop_pending = self.estop_pending, None
        was = self.loop.clear_latch() if self.loop is not None else (pending[0] if pending else "")
        guard = self.ctrl.stack.guard.latched
        if guard:
            self.ctrl.stack.reset()
        if was or guard:
            self.ctrl.set_actuator_state(True, "reset")
        cleared = "; ".join(filter(None, (was, guard and f"controller guard: {guard}")))
        resp.message = f"cleared: {cleared}" if cleared else "no latched fault"
        self.rt_node.get_logger().info(f"reset: {resp.message}")
        return resp

    def clear_trip(self) -> str:
        """The loop's latch, cleared by the bridge's ~/reset: the controller resumes with the bridge."""
        return self.loop.clear_latch()

    def telemetry_publishers(self) -> list:
        return self.io.telemetry_publishers() + [self.ctrl.pub_cmd, self.ctrl.pub_state]

    def wait_for_readers(self, timeout: float) -> None:
        """Start only once every telemetry topic has a matched reader (the bench's reader run)."""
        t_end = time.monotonic() + timeout
        while not all(p.get_subscription_count() for p in self.telemetry_publishers()):
            if time.monotonic() > t_end:
                raise RuntimeError(f"telemetry readers not matched within {timeout:g} s")
            self.ex.spin_once(timeout_sec=0.05)

    def run(self) -> dict:
        with CpuLatencyRequest(self.rt.cpu_dma_latency_us) as pm:
            return self._run(pm)

    def _run(self, pm) -> dict:
        warn = "; ".join(filter(None, (apply_rt(self.rt), pm.warning)))
        if warn:
            self.rt_node.get_logger().warn(warn)
        io = self.io
        old = {}
        stop = []                       # a signal before the loop runs: it never starts

        def on_signal(*_):
            stop.append(True)
            if self.loop is not None:
                self.loop.stop = True
        try:
            # the flag handlers come first: a Ctrl-C during the bridge's configure / activate ends in
            # the safe exit below, not in a KeyboardInterrupt past it (issue 31)
            for sig in (signal.SIGINT, signal.SIGTERM):
                old[sig] = signal.signal(sig, on_signal)
            if self.rt.source == "bridge":
                io.trigger_configure()
                if io.io is None:
                    raise RuntimeError(f"cannot open CAN {io.cfg.can.interface}:{io.cfg.can.channel} (see the log)")
                if not stop:
                    io.trigger_activate()
            publish = self.publish_ring if self.ring is not None else self.publish
            self.loop = loop = RtLoop(io, self.ctrl.step, self.rt, self.dt, self.n, self.ctrl.stack.safe_value,
                                      publish, self.spin, self.publish_diag, self.on_trip,
                                      held=self.ctrl.stack.held_output)
            if self.rt.source == "bridge":
                io.reset_hooks.append(self.clear_trip)
                io.state_hooks.append(self.ctrl.set_actuator_state)     # the controller holds while it is stopped
            loop.stop = bool(stop)
            if self.estop_pending is not None:              # an e-stop taken while the process was starting
                loop.request_latch(*self.estop_pending)
                self.estop_pending = None
            res = loop.run()
        finally:
            try:
                self.safe_exit()          # still under the flag handlers: a second Ctrl-C cannot cut it short
            finally:
                for sig, h in old.items():
                    signal.signal(sig, h)
        if self.rt.source == "bridge":
            res["bridge"] = io.status()
        res.update(self.close_ring())
        res["rt_warning"] = warn
        self.rt_node.get_logger().info("loop done: " + ", ".join(
            f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in res.items() if not isinstance(v, dict)))
        if res.get("error"):
            self.rt_node.get_logger().error(res["error"])
        return res

    def safe_exit(self) -> None:
        """Always end safe: the I/O first (the bridge sends stop three times and closes the bus),
        then the controller's safe command, as each node does on its own exit path."""
        self.io.on_exit()
        self.ctrl.on_exit("loop stopped")

    def destroy(self) -> None:
        self.close_ring(timeout=5.0)
        if self.estop_service is not None:
            self.estop_service.destroy()
        if self.relay is not None:
            self.relay.destroy()
        for node in (self.io, self.ctrl, self.rt_node):
            node.destroy_node()


def _params_file(argv) -> str:
    """The --params-file of the command line, when there is exactly one (stored in the tap's bag)."""
    files = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--params-file"]
    return files[0] if len(files) == 1 else ""


def exit_code(res: dict) -> int:
    """The process's exit code from the loop's totals (ehs_ros.runner's codes): 1 the loop never ran
    (no sample from the board), 4 it ended latched - its own latch (missed ticks, the e-stop) or the
    bridge's fault (``latched_fault`` says which) -, else 0."""
    bridge = res.get("bridge") or {}
    res["latched_fault"] = res.get("latched") or (bridge.get("fault", "") if bridge.get("state") == "fault" else "")
    if res.get("error"):
        return EXIT_FAILED
    return EXIT_LATCHED if res["latched_fault"] else EXIT_OK


def compose_and_run(wait_for_readers: bool = False, timeout: float = 10.0, exiting: bool = False) -> dict:
    """Build the composed process (rclpy initialised), run the loop, end safe, destroy the nodes.
    Returns the loop's totals (+ ``rt_warning``, ``bridge``).  ``wait_for_readers``: start only once
    every telemetry topic has a matched reader (bench).  ``exiting``: the process ends afterwards
    (``main``): the DDS teardown is bounded by :func:`ehs_ros.teardown.arm_exit_watchdog` once the
    output is safe."""
    c = Composed()
    try:
        if wait_for_readers:
            c.wait_for_readers(timeout)
        res = c.run()
        res["exit_code"] = exit_code(res)
        if res["exit_code"] == EXIT_LATCHED:
            c.rt_node.get_logger().error(f"ended with a latched safety fault: {res['latched_fault']} "
                                         f"(exit code {EXIT_LATCHED})")
        if exiting:
            from ehs_ros.teardown import arm_exit_watchdog
            arm_exit_watchdog(res["exit_code"])
            for sig in (signal.SIGINT, signal.SIGTERM):      # safe already: a late signal may not kill the teardown
                signal.signal(sig, signal.SIG_IGN)
    finally:
        # also after an exception (issue 31: the tap process, the ring and the nodes outlived it)
        c.destroy()
    return res


def main(args=None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_core.params import ConfigError
    from ehs_ros.runner import command_line
    early = command_line("rt_loop", __doc__, args)
    if early is not None:
        return early
    synchronous_publishing()
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        res = compose_and_run(exiting=True)
    except ConfigError as e:
        print(f"rt_loop: configuration error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:                            # e.g. the CAN bus cannot be opened
        print(f"rt_loop: {e}", file=sys.stderr)
        return 2
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    return res["exit_code"]


if __name__ == "__main__":
    raise SystemExit(main())
