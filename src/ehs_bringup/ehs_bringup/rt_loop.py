"""The composed real-time loop: plant (sim) + observer + controller in one process at 1 kHz.

    ros2 run ehs_bringup rt_loop --ros-args --params-file config/scenarios/ch6a_esmobc.yaml [-p ehs_rt.seconds:=60]

Why one loop thread and no executor thread (docs/architecture.md, notes/timing.md): a
loop thread beside an executor thread loses 7-41 % of its deadlines to the GIL, each
DDS hop costs 100-200 us, and an executor wake-up costs 300-400 us of CPU.  So the main
thread sleeps to absolute deadlines (clock_nanosleep, 1 ns timer slack) and per tick:

    read (plant.measure) -> estimate + control (ControlStack.step) -> write (plant.advance)
    -> telemetry (publish; skipped, and counted, when the tick is late) -> rarely, spin_once(0)

The plant and the controller stay two nodes (``ehs_plant``, ``ehs_controller``), each
publishing its own topics with its own parameters from the scenario file; the ``ehs_rt``
node holds the loop's parameters and publishes the timing diagnostics (loop rate,
period jitter p50/p99/max, sensor-to-command latency, execution time per stage, missed
deadlines) on /diagnostics at 1 Hz with warn/error levels from YAML.  After
``max_consecutive_misses`` missed ticks in a row the command goes to its safe value and
the fault latches.  GC is frozen for the run; SCHED_FIFO and CPU affinity come from YAML
and the loop warns when the system does not permit them.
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
    """The composed loop; ``nodes`` supplies publishers, the loop owns the timing."""

    def __init__(self, plant_cfg, ctrl_cfg, rt: RtParams, publish=None, spin=None, diag=None):
        from ehs_core.simulation import ControlStack, PlantSimulator
        self.plant = PlantSimulator(plant_cfg)
        self.stack = ControlStack(ctrl_cfg)
        self.rt = rt
        self.dt = plant_cfg.run.dt
        self.n = int(round((rt.seconds or plant_cfg.run.duration) / self.dt))
        self.stats = LoopStats(self.dt, rt.thresholds)
        self.publish = publish
        self.spin = spin
        self.diag = diag
        self.safe_value = ctrl_cfg.output.safe_value
        self.latched = ""
        self.telemetry_skipped = 0
        self.stop = False
        self.windows = []

    def run(self) -> dict:
        sleeper = Sleeper()
        period = int(round(self.dt * 1e9))
        budget = self.rt.telemetry_budget_us * 1e-6
        gc.collect()
        gc.freeze()
        gc_was = gc.isenabled()
        gc.disable()
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        w0 = time.monotonic()
        start = time.monotonic_ns() + 2 * period
        next_diag = 1.0
        mono = time.monotonic
        try:
            for k in range(self.n + 1):
                if self.stop:
                    break
                deadline = start + k * period
                sleeper.until(deadline)
                t_wake = mono()
                lateness = t_wake - deadline * 1e-9
                m = self.plant.measure()                         # read
                t1 = mono()
                out = self.stack.step(m)                         # estimate + control
                u = out.command.u
                if self.latched:
                    u = self.safe_value
                t2 = mono()
                if k < self.n:
                    self.plant.advance(u)                        # write
                t3 = mono()
                tel = 0.0
                if self.publish is not None:
                    if t3 - t_wake < budget:
                        self.publish(m, out, self.plant, u)
                        tel = mono() - t3
                    else:
                        self.telemetry_skipped += 1
                missed = self.stats.tick(lateness, {"read": t1 - t_wake, "estimate_control": t2 - t1,
                                                    "write": t3 - t2, "telemetry": tel}, mono() - t_wake)
                if missed and self.stats.tripped and not self.latched:
                    self.latched = (f"{self.stats.consecutive} consecutive missed ticks at sample {k}: "
                                    f"output at its safe value")
                if self.spin is not None and k % self.rt.spin_every == 0 and mono() - t_wake < budget:
                    self.spin()
                if k * self.dt >= next_diag:
                    next_diag += 1.0
                    w = self.stats.window()
                    w.update(telemetry_skipped=self.telemetry_skipped, latched=self.latched)
                    self.windows.append(w)
                    if self.diag is not None:
                        self.diag(w)
        finally:
            if gc_was:
                gc.enable()
            gc.unfreeze()
        wall = time.monotonic() - w0
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        tot = self.stats.totals()
        tot.update(seconds=wall, rate_hz=tot["ticks"] / wall if wall else math.nan, cpu_pct=100.0 * cpu / wall,
                   telemetry_skipped=self.telemetry_skipped, latched=self.latched)
        return tot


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
    """The three nodes of the composed process, parameters from the params file."""
    from rclpy.node import Node

    from ehs_core.config import controller_config, controller_specs, plant_config, plant_specs
    from ehs_core.params import from_mapping, specs
    from ehs_msgs.msg import ActuatorCommand, ControllerState, PlantTruth, SensorState
    from ehs_ros import diag, topics
    from ehs_ros.params import ParamBinder
    plant = Node("ehs_plant")
    pb = ParamBinder(plant, plant_config, plant_specs)
    ctrl = Node("ehs_controller")
    cb = ParamBinder(ctrl, controller_config, controller_specs)
    rtn = Node("ehs_rt")
    shared = ("run", "model")          # the /** section reaches every node of the process
    rb = ParamBinder(rtn, lambda d: from_mapping(RtParams, {k: v for k, v in d.items() if k not in shared}, ""),
                     lambda c: specs(RtParams, "", c))
    rt = rb.config
    pubs = {"sensor": plant.create_publisher(SensorState, topics.SENSOR_STATE, topics.LOOP_PUB),
            "truth": plant.create_publisher(PlantTruth, topics.TRUTH, topics.TELEMETRY),
            "cmd": ctrl.create_publisher(ActuatorCommand, topics.COMMAND, topics.LOOP_PUB),
            "state": ctrl.create_publisher(ControllerState, topics.CONTROLLER_STATE, topics.TELEMETRY),
            "diag": rtn.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, 10)}
    return plant, pb, ctrl, cb, rtn, rt, pubs


def make_publish(cb, pubs):
    """The loop's telemetry: each node's own topics, published after the command is written."""
    from ehs_ros import convert
    kind, ctype = cb.config.input_kind, cb.config.controller_type

    from ehs_msgs.msg import ActuatorCommand, SensorState
    sensor_msg, cmd_msg = SensorState(), ActuatorCommand()     # refilled every tick: no allocation

    def publish(m, out, sim, u):
        pubs["sensor"].publish(convert.sensor_msg(m, msg=sensor_msg))
        pubs["cmd"].publish(convert.command_msg(out.command, m.k, m.t, kind, cmd_msg))
        pubs["state"].publish(convert.controller_state_msg(ctype, m.k, out.reference, out.command))
        pubs["truth"].publish(convert.truth_msg(sim.truth()))
    return publish


def make_executor(*nodes):
    from rclpy.experimental import EventsExecutor
    ex = EventsExecutor()
    for n in nodes:
        ex.add_node(n)
    return ex


def main(args=None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_core.params import ConfigError
    from ehs_ros import convert, diag
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        plant, pb, ctrl, cb, rtn, rt, pubs = make_nodes()
    except ConfigError as e:
        print(f"rt_loop: configuration error: {e}", file=sys.stderr)
        rclpy.shutdown()
        return 2
    warn = apply_rt(rt)
    if warn:
        rtn.get_logger().warn(warn)
    ex = make_executor(plant, ctrl, rtn)

    def publish_diag(w):
        level = {"ok": diag.OK, "warn": diag.WARN, "error": diag.ERROR}[w["level"]]
        st = diag.status("ehs_rt: loop", "composed", level, w.get("latched") or w["level"],
                         {k: (f"{v:.1f}" if isinstance(v, float) else v) for k, v in w.items()})
        pubs["diag"].publish(diag.array(rtn.get_clock().now().to_msg(), st))

    loop = RtLoop(pb.config, cb.config, rt, make_publish(cb, pubs), lambda: ex.spin_once(timeout_sec=0.0),
                  publish_diag)
    signal.signal(signal.SIGINT, lambda *_: setattr(loop, "stop", True))
    signal.signal(signal.SIGTERM, lambda *_: setattr(loop, "stop", True))
    res = loop.run()
    # the safe value once more on the way out, as every controller node does
    from ehs_core.signals import safe_command
    c = safe_command(cb.config.output.safe_value, 0.0, "loop stopped")
    pubs["cmd"].publish(convert.command_msg(c, loop.plant.k + 1, loop.plant.t, cb.config.input_kind))
    rtn.get_logger().info("loop done: " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                                     for k, v in res.items()))
    for n in (plant, ctrl, rtn):
        n.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
