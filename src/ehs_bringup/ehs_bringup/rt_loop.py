"""The composed real-time loop: plant (sim) or CAN bridge + observer + controller in one process.

    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/ch6a_esmobc.yaml [-p ehs_rt:seconds:=60]
    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/hw_emulated_rt_ch6a_esmobc.yaml
    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/bench_ch6a_esmobc.yaml \
        -p ehs_rt:fifo_priority:=80 -p ehs_rt:cpu:=3                                  # the rig

Why one loop thread and no executor thread (docs/architecture.md, notes/timing.md): a
loop thread beside an executor thread loses 7-41 % of its deadlines to the GIL, each
DDS hop costs 100-200 us, and an executor wake-up costs 300-400 us of CPU.  So the main
thread does, per tick:

    read -> estimate + control (ControlStack.step) -> write
    -> telemetry (published only to matched readers; skipped, and counted, when the tick is late)
    -> every 20 ticks spin_once(0) (parameters, services)

``ehs_rt.source: sim`` - read is plant.measure, write plant.advance, and the loop sleeps to
absolute 1 kHz deadlines (clock_nanosleep, 1 ns timer slack).  ``ehs_rt.source: bridge`` -
read waits for the board's next complete sample on the CAN bus, write sends the MotorCommand
frame (ehs_hw_bridge.rt_io.BridgeIO: the bridge's watchdogs, limits and latched faults), so
the board's sampling clock paces the loop; on every exit the motor gets stop three times.

The I/O node (``ehs_plant`` or ``ehs_bridge``) and the controller stay nodes, each
publishing its own topics with its own parameters from the scenario file; the ``ehs_rt``
node holds the loop's parameters and publishes the timing diagnostics (loop rate,
period jitter p50/p99/max, sensor-to-command latency, execution time per stage, missed
deadlines) on /diagnostics at 1 Hz with warn/error levels from YAML.  After
``max_consecutive_misses`` missed ticks in a row the command goes to its safe value and
the fault latches.  GC is frozen for the run; SCHED_FIFO and CPU affinity come from YAML
and the loop warns when the system does not permit them.  Fast DDS publishes synchronously
(see :func:`synchronous_publishing`).
"""
from __future__ import annotations

import ctypes
import gc
import math
import os
import resource
import signal
import sys
import time
from dataclasses import dataclass

from ehs_core.params import check_ranges, pfield
from ehs_core.timing import LoopStats, TimingThresholds

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
PR_SET_TIMERSLACK = 29


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class Sleeper:
    """Sleep to absolute CLOCK_MONOTONIC deadlines (clock_nanosleep TIMER_ABSTIME), 1 ns timer slack."""

    def __init__(self):
        try:
            self.libc = ctypes.CDLL("libc.so.6", use_errno=True)
            self.libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)
            self._ts = _Timespec()
            self.ok = True
        except OSError:
            self.ok = False

    def until(self, deadline_ns: int) -> None:
        if not self.ok:
            rem = deadline_ns - time.monotonic_ns()
            if rem > 0:
                time.sleep(rem * 1e-9)
            return
        self._ts.tv_sec, self._ts.tv_nsec = divmod(deadline_ns, 1_000_000_000)
        while self.libc.clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ctypes.byref(self._ts), None) == 4:
            pass                                         # EINTR: sleep on to the same deadline


@dataclass(frozen=True)
class RtParams:
    seconds: float = pfield(0.0, doc="run length [s]; 0 = the scenario's run.duration", unit="s", lo=0.0)
    fifo_priority: int = pfield(0, doc="SCHED_FIFO priority of the loop (0 = normal scheduling)", lo=0, hi=99)
    cpu: int = pfield(-1, doc="pin the process to this CPU (-1 = no pinning)", lo=-1, hi=1023)
    telemetry_budget_us: float = pfield(500.0, doc="publish telemetry only if the tick has used less than this",
                                        unit="us", lo=0.0)
    spin_every: int = pfield(20, doc="service the executor (parameters, services) every N ticks", lo=1)
    source: str = pfield("sim", doc="sim: the sim plant, clocked by this loop; bridge: the CAN bridge "
                         "(the scenario's ehs_bridge section), clocked by the board's samples",
                         choices=("sim", "bridge"), runtime=False)
    start_timeout: float = pfield(2.0, doc="bridge: wait this long for the board's first sample", unit="s",
                                  lo=0.0, lo_open=True)
    thresholds: TimingThresholds = pfield(TimingThresholds(), doc="diagnostic levels")

    def __post_init__(self):
        check_ranges(self)


def apply_rt(p: RtParams) -> str:
    """CPU affinity and SCHED_FIFO for the calling thread; returns a warning ('' when all applied)."""
    warn = []
    if p.cpu >= 0:
        try:
            os.sched_setaffinity(0, {p.cpu})
        except OSError as e:
            warn.append(f"CPU affinity {p.cpu} not applied ({e.strerror})")
    if p.fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(p.fifo_priority))
        except (OSError, PermissionError) as e:
            warn.append(f"SCHED_FIFO {p.fifo_priority} not permitted ({getattr(e, 'strerror', e)}): "
                        "running at normal priority (needs root or an rtprio limit)")
    return "; ".join(warn)


class RtLoop:
    """The composed loop; ``publish``/``spin``/``diag`` connect it to ROS, the loop owns the timing.

    ``io`` None: the sim plant (PlantSimulator with the scenario's true parameters), clocked by
    this loop's own absolute deadlines.  ``io`` a :class:`ehs_hw_bridge.rt_io.BridgeIO`: the
    board's samples clock the loop (read blocks until a sample is complete; lateness is its
    arrival against the previous arrival + dt; no sample within two periods is a missed tick).
    """

    def __init__(self, plant_cfg, ctrl_cfg, rt: RtParams, publish=None, spin=None, diag=None, io=None):
        from ehs_core.simulation import ControlStack, PlantSimulator
        self.io = io
        self.plant = PlantSimulator(plant_cfg) if io is None else None
        self.stack = ControlStack(ctrl_cfg)
        self.rt = rt
        self.dt = ctrl_cfg.run.dt
        self.n = int(round((rt.seconds or ctrl_cfg.run.duration) / self.dt))
        self.stats = LoopStats(self.dt, rt.thresholds)
        self.publish = publish
        self.spin = spin
        self.diag = diag
        self.safe_value = ctrl_cfg.output.safe_value
        self.latched = ""
        self.telemetry_skipped = 0
        self.stop = False
        self.windows = []
        self.error = ""
        self.last_k = None

    def run(self) -> dict:
        gc.collect()
        gc.freeze()
        gc_was = gc.isenabled()
        gc.disable()
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        c0 = time.thread_time()
        w0 = time.monotonic()
        try:
            if self.io is None:
                self._run_clocked()
            else:
                self._run_sampled()
        finally:
            if gc_was:
                gc.enable()
            gc.unfreeze()
        wall = time.monotonic() - w0
        thread_cpu = time.thread_time() - c0
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        tot = self.stats.totals()
        tot.update(seconds=wall, rate_hz=tot["ticks"] / wall if wall else math.nan, cpu_pct=100.0 * cpu / wall,
                   loop_thread_cpu_pct=100.0 * thread_cpu / wall,
                   telemetry_skipped=self.telemetry_skipped, latched=self.latched, error=self.error)
        return tot

    # one tick after the read: estimate + control -> write -> telemetry -> stats -> services
    def _tick(self, k: int, m, t_wake: float, t1: float, lateness: float, budget: float, mono) -> None:
        self.last_k = m.k
        out = self.stack.step(m)                                 # estimate + control
        u = out.command.u
        if self.latched:
            u = self.safe_value
        t2 = mono()
        if self.io is None:
            if k < self.n:
                self.plant.advance(u)                            # write
        else:
            self.io.write(u, m)
        t3 = mono()
        tel = 0.0
        if self.publish is not None:
            if t3 - t_wake < budget:
                self.publish(m, out, self.plant, u)
                tel = mono() - t3
            else:
                self.telemetry_skipped += 1
        self._account(k, lateness, {"read": t1 - t_wake, "estimate_control": t2 - t1, "write": t3 - t2,
                                    "telemetry": tel}, mono() - t_wake)
        if self.spin is not None and k % self.rt.spin_every == 0 and mono() - t_wake < budget:
            self.spin()

    def _account(self, k: int, lateness: float, stages: dict, busy: float) -> None:
        missed = self.stats.tick(lateness, stages, busy)
        if missed and self.stats.tripped and not self.latched:
            self.latched = (f"{self.stats.consecutive} consecutive missed ticks at sample {k}: "
                            f"output at its safe value")
            if self.io is not None:
                self.io.write(self.safe_value, None)
        if k * self.dt >= self._next_diag:
            self._next_diag += 1.0
            w = self.stats.window()
            w.update(telemetry_skipped=self.telemetry_skipped, latched=self.latched)
            if self.io is not None:
                w.update(self.io.status())
            self.windows.append(w)
            if self.diag is not None:
                self.diag(w)

    def _run_clocked(self) -> None:
        sleeper = Sleeper()
        period = int(round(self.dt * 1e9))
        budget = self.rt.telemetry_budget_us * 1e-6
        start = time.monotonic_ns() + 2 * period
        self._next_diag = 1.0
        mono = time.monotonic
        measure = self.plant.measure
        for k in range(self.n + 1):
            if self.stop:
                break
            deadline = start + k * period
            sleeper.until(deadline)
            t_wake = mono()
            lateness = t_wake - deadline * 1e-9
            m = measure()                                        # read
            self._tick(k, m, t_wake, mono(), lateness, budget, mono)

    def _run_sampled(self) -> None:
        io, dt = self.io, self.dt
        budget = self.rt.telemetry_budget_us * 1e-6
        self._next_diag = 1.0
        mono = time.monotonic
        io.flush()
        m = io.read(mono() + self.rt.start_timeout)
        if m is None:
            self.error = f"no sample from the board within {self.rt.start_timeout:g} s"
            io.write(self.safe_value, None)
            return
        expected = None
        k = 0
        while k <= self.n and not self.stop:
            if m is not None:
                t_wake = io.arrival
                lateness = 0.0 if expected is None else t_wake - expected
                expected = t_wake + dt
                self._tick(k, m, t_wake, mono(), lateness, budget, mono)
            else:                                                # no sample within two periods
                lateness = mono() - expected
                expected += dt
                self._account(k, lateness, {}, 0.0)
            k += 1
            m = io.read(expected + dt)


def bare_loop(seconds: float, dt: float = 1e-3) -> dict:
    """The machine's own noise: the same sleeper with no work (no ROS), measured like the loop."""
    sleeper = Sleeper()
    period = int(round(dt * 1e9))
    stats = LoopStats(dt)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    w0 = time.monotonic()
    start = time.monotonic_ns() + 2 * period
    for k in range(int(seconds / dt)):
        deadline = start + k * period
        sleeper.until(deadline)
        stats.tick(time.monotonic() - deadline * 1e-9, {}, 0.0)
    wall = time.monotonic() - w0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    tot = stats.totals()
    tot.update(seconds=wall, cpu_pct=100.0 * ((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)) / wall)
    return tot


# --------------------------------------------------------------------------- ROS side
def make_nodes(args=None):
    """The three nodes of the composed process, parameters from the params file: the I/O node
    (``ehs_plant`` for the sim, ``ehs_bridge`` for the bridge: ``ehs_rt.source``), the
    controller, and ``ehs_rt`` (the loop's own parameters and diagnostics)."""
    from rclpy.node import Node

    from ehs_core.config import controller_config, controller_specs, plant_config, plant_specs
    from ehs_core.params import from_mapping, specs
    from ehs_msgs.msg import ActuatorCommand, ControllerState, PlantTruth, SensorState
    from ehs_ros import diag, topics
    from ehs_ros.params import ParamBinder
    rtn = Node("ehs_rt")
    shared = ("run", "model")          # the /** section reaches every node of the process
    rb = ParamBinder(rtn, lambda d: from_mapping(RtParams, {k: v for k, v in d.items() if k not in shared}, ""),
                     lambda c: specs(RtParams, "", c))
    rt = rb.config
    if rt.source == "bridge":
        from ehs_hw_bridge.config import bridge_config, bridge_specs
        io_node = Node("ehs_bridge")
        pb = ParamBinder(io_node, bridge_config, bridge_specs)
    else:
        io_node = Node("ehs_plant")
        pb = ParamBinder(io_node, plant_config, plant_specs)
    ctrl = Node("ehs_controller")
    cb = ParamBinder(ctrl, controller_config, controller_specs)
    if cb.config.input_kind != "pump_speed" and rt.source == "bridge":
        from ehs_core.params import ConfigError
        raise ConfigError("ehs_rt.source", "the bridge drives the pump (EHA); this scenario's model is "
                                           f"{cb.config.nominal.type} ({cb.config.input_kind})")
    pubs = {"sensor": io_node.create_publisher(SensorState, topics.SENSOR_STATE, topics.LOOP_PUB),
            "cmd": ctrl.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP_PUB),
            "state": ctrl.create_publisher(ControllerState, topics.CONTROLLER_STATE, topics.TELEMETRY),
            "diag": rtn.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, 10)}
    if rt.source == "sim":
        pubs["truth"] = io_node.create_publisher(PlantTruth, topics.TRUTH, topics.TELEMETRY)
    return io_node, pb, ctrl, cb, rtn, rt, pubs


def make_bridge_io(bcfg, dt: float, n_samples: int, log=print):
    """Open the CAN bus of the ``ehs_bridge`` section (and start the in-process emulator when
    ``emulator.enabled``); returns (BridgeIO, emulator stop event or None).  Raises RuntimeError
    with the reason when the bus cannot be opened."""
    from ehs_core.config import find_config, load_scenario
    from ehs_hw_bridge.protocol import Codec, open_bus
    from ehs_hw_bridge.rt_io import BridgeIO, start_emulator
    c = bcfg.can
    codec = Codec(c)
    try:
        bus = open_bus(c)
    except Exception as e:  # noqa: BLE001 - python-can raises per-interface errors
        raise RuntimeError(f"cannot open CAN {c.interface}:{c.channel}: {e}") from None
    io = BridgeIO(bcfg.bridge, codec, bus, dt)
    stop = None
    if bcfg.emulator.enabled:
        scn = load_scenario(str(find_config(bcfg.emulator.scenario)))
        _th, stop, _core = start_emulator(scn.plant, codec, bcfg.bridge.md03, bcfg.bridge.transmitter, c.channel,
                                          n_samples + 1000, dt)
        log(f"bench emulator on the virtual bus '{c.channel}' (plant of {bcfg.emulator.scenario}), real time")
    io.activate()
    return io, stop


def make_publish(cb, pubs):
    """The loop's telemetry: each node's own topics, published after the command is written.
    Every message is refilled in place, and a topic without a matched reader is neither built
    nor published (DDS would drop the sample; the plant and controller nodes do the same)."""
    from ehs_ros import convert
    kind, ctype = cb.config.input_kind, cb.config.controller_type

    from ehs_msgs.msg import ActuatorCommand, ControllerState, PlantTruth, SensorState
    sensor_msg, cmd_msg, state_msg, truth_msg = SensorState(), ActuatorCommand(), ControllerState(), PlantTruth()
    p_sensor, p_cmd, p_state, p_truth = pubs["sensor"], pubs["cmd"], pubs["state"], pubs.get("truth")

    def publish(m, out, sim, u):
        if p_sensor.get_subscription_count():
            p_sensor.publish(convert.sensor_msg(m, msg=sensor_msg))
        if p_cmd.get_subscription_count():
            p_cmd.publish(convert.command_msg(out.command, m.k, m.t, kind, cmd_msg))
        if p_state.get_subscription_count():
            p_state.publish(convert.controller_state_msg(ctype, m.k, out.reference, out.command, state_msg))
        if sim is not None and p_truth is not None and p_truth.get_subscription_count():
            p_truth.publish(convert.truth_msg(sim.truth(), truth_msg))
    return publish


def make_executor(*nodes):
    from ehs_ros.runner import make_executor as events_executor
    ex = events_executor()
    for n in nodes:
        ex.add_node(n)
    return ex


def synchronous_publishing() -> None:
    """Fast DDS writes in the publishing thread unless the user chose otherwise: with a reader of
    all four telemetry topics, asynchronous publishing (a hand-off to Fast DDS's writer thread per
    message) cost 43-44 % CPU and 1.9-4.8 % missed ticks here, synchronous 38-39 % and 0.2-0.3 %
    (5-s runs; docs/realtime.md).  Must run before rclpy.init."""
    os.environ.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")


def add_bridge_services(node, io, loop_ref):
    """``~/estop`` and ``~/reset`` (std_srvs/Trigger) on the composed loop's bridge node, as
    bridge_node has them.  They run in the loop thread (the executor is spun from it), so they
    act between two ticks.  reset also clears the loop's own consecutive-miss latch."""
    from std_srvs.srv import Trigger

    def estop(_req, resp):
        io.estop()
        node.get_logger().error("e-stop service: motor stopped (latched; ~/reset clears it)")
        resp.success = True
        resp.message = "motor stopped (latched; ~/reset to clear)"
        return resp

    def reset(_req, resp):
        was = io.reset()
        loop = loop_ref()
        latched = loop.latched if loop is not None else ""
        if loop is not None:
            loop.latched = ""
            loop.stats.consecutive = 0
        cleared = "; ".join(x for x in (was, latched) if x)
        resp.success = True
        resp.message = f"cleared: {cleared}" if cleared else "no latched fault"
        node.get_logger().info(f"reset: {resp.message}")
        return resp
    node.create_service(Trigger, "~/estop", estop)
    node.create_service(Trigger, "~/reset", reset)


def compose_and_run(wait_for_readers: bool = False, timeout: float = 10.0, exiting: bool = False) -> dict:
    """Build the composed process (rclpy initialised), run the loop, and always end safe: the
    bridge sends stop three times and closes the bus, the controller publishes its safe value
    once more; then the nodes are destroyed.  Returns the loop's totals (+ ``rt_warning``).
    ``wait_for_readers``: start only once every telemetry topic has a matched reader (bench).
    ``exiting``: the process ends afterwards (``main``): the DDS teardown is bounded by
    :func:`ehs_ros.teardown.arm_exit_watchdog` once the output is safe."""
    from ehs_core.signals import safe_command
    from ehs_ros import convert, diag
    io_node, pb, ctrl, cb, rtn, rt, pubs = make_nodes()
    warn = apply_rt(rt)
    if warn:
        rtn.get_logger().warn(warn)
    ex = make_executor(io_node, ctrl, rtn)

    def publish_diag(w):
        level = {"ok": diag.OK, "warn": diag.WARN, "error": diag.ERROR}[w["level"]]
        st = diag.status("ehs_rt: loop", f"composed ({rt.source})", level, w.get("latched") or w["level"],
                         {k: (f"{v:.1f}" if isinstance(v, float) else v) for k, v in w.items()})
        pubs["diag"].publish(diag.array(rtn.get_clock().now().to_msg(), st))

    if wait_for_readers:
        tel = [p for k, p in pubs.items() if k != "diag"]
        t_end = time.monotonic() + timeout
        while not all(p.get_subscription_count() for p in tel):
            if time.monotonic() > t_end:
                raise RuntimeError(f"telemetry readers not matched within {timeout:g} s")
            ex.spin_once(timeout_sec=0.05)
    io = emu_stop = loop = None
    old = {}
    try:
        if rt.source == "bridge":
            n = int(round((rt.seconds or cb.config.run.duration) / cb.config.run.dt))
            io, emu_stop = make_bridge_io(pb.config, cb.config.run.dt, n, log=rtn.get_logger().info)
            add_bridge_services(io_node, io, lambda: loop)
        loop = RtLoop(pb.config if io is None else None, cb.config, rt, make_publish(cb, pubs),
                      lambda: ex.spin_once(timeout_sec=0.0), publish_diag, io=io)
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, lambda *_: setattr(loop, "stop", True))
        res = loop.run()
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if io is not None:
            io.close()                                   # motor stopped before anything else
            if emu_stop is not None:
                emu_stop.set()
        c = safe_command(cb.config.output.safe_value, 0.0, "loop stopped")
        k = (loop.last_k + 1) if loop is not None and loop.last_k is not None else 0
        pubs["cmd"].publish(convert.command_msg(c, k, k * cb.config.run.dt, cb.config.input_kind))
    if io is not None:
        res["bridge"] = io.status()
    res["rt_warning"] = warn
    rtn.get_logger().info("loop done: " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                                     for k, v in res.items() if not isinstance(v, dict)))
    if io is not None:
        b = res["bridge"]
        io_node.get_logger().info(f"bridge stopped ({b['state']}{': ' + b['fault'] if b['fault'] else ''}); "
                                  f"{b['frames_in']} frames in, {b['frames_sent']} sent, "
                                  f"{b['stop_frames_sent']} stop frames")
    if res.get("error"):
        rtn.get_logger().error(res["error"])
    if exiting:
        from ehs_ros.teardown import arm_exit_watchdog
        arm_exit_watchdog(4 if res.get("error") else 0)
    for node in (io_node, ctrl, rtn):
        node.destroy_node()
    return res


def main(args=None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_core.params import ConfigError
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
    return 4 if res.get("error") else 0


if __name__ == "__main__":
    raise SystemExit(main())
