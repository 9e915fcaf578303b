"""The real-time loop core (ROS-free, clock-owning): read -> estimate + control -> write, at 1 kHz.

One thread owns the hot path and the deadlines.  Per tick:

    read (the I/O's sample) -> control (the controller node's step) -> write (the I/O)
    -> publish (telemetry; skipped, and counted, when the tick is late)
    -> every ``spin_every`` ticks: spin (parameters, services)

The I/O is a :class:`LoopIO`:

* clocked (``clocked = True``, the sim plant): the loop sleeps to absolute CLOCK_MONOTONIC
  deadlines (clock_nanosleep, 1 ns timer slack) and reads at once;
* sampled (``clocked = False``, the CAN board): ``read`` blocks until the board's next
  complete sample, so the board's sampling clock paces the loop and the two clocks cannot
  beat; lateness is the arrival against the previous arrival + dt, and no sample within two
  periods is a missed tick.

Timing statistics are :class:`~ehs_runtime.timing.LoopStats`.  After
``max_consecutive_misses`` missed ticks in a row the output goes to its safe value and the
fault latches (ros2_control's controller manager turns a missed update into an error the
same way).  ehs_bringup.rt_loop wires the ROS nodes to this core.
"""
from __future__ import annotations

import ctypes
import gc
import math
import os
import resource
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Protocol

from ehs_core.params import ParamSet, pfield
from ehs_core.signals import Measurement

from .timing import LoopStats, TimingThresholds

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


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (one of another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class CpuLatencyRequest:
    """A PM QoS request for the CPUs' wake-up latency (Linux ``/dev/cpu_dma_latency``), held while
    the loop runs, as cyclictest and the RT-Linux tuning guides do (docs/realtime.md).

    An idle CPU enters an idle state whose exit costs wake-up latency: on a VM, the vCPU halts and
    the hypervisor must resume it.  Every hop of a loop that sleeps between ticks pays it - the
    separate-process graph here four times per tick (measured: round trip p50 249 -> 135 us, p99
    654 -> 300 us with the request at 0 us).  The kernel keeps the request only while the file is
    open, so it ends with the process however it ends (also on SIGKILL).  It is machine-wide: every
    CPU polls instead of sleeping while it is held (power, heat - a bench PC's choice, off by default).
    """

    PATH = "/dev/cpu_dma_latency"

    def __init__(self, us: int, path: str = PATH):
        self.us = us
        self.fd = None
        self.warning = ""
        if us < 0:
            return
        try:
            self.fd = os.open(path, os.O_WRONLY)
            os.write(self.fd, int(us).to_bytes(4, "little", signed=True))
        except OSError as e:
            self.close()
            self.warning = (f"cpu_dma_latency {us} us not applied ({e.strerror}: {path}; needs root or a udev "
                            "rule giving the bench user write access): CPUs keep their idle states")

    @property
    def held(self) -> bool:
        return self.fd is not None

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass(frozen=True)
class RtParams(ParamSet):
    seconds: float = pfield(0.0, doc="run length [s]; 0 = the scenario's run.duration (at most a day)", unit="s",
                            lo=0.0, hi=86400.0, runtime=False)
    fifo_priority: int = pfield(0, doc="SCHED_FIFO priority of the loop (0 = normal scheduling)", lo=0, hi=99,
                                runtime=False)
    cpu: int = pfield(-1, doc="pin the process to this CPU (-1 = no pinning)", lo=-1, hi=1023, runtime=False)
    cpu_dma_latency_us: int = pfield(-1, doc="hold a PM QoS request for this CPU wake-up latency while the loop "
                                     "runs (/dev/cpu_dma_latency; 0 = CPUs never enter an idle state; -1 = leave "
                                     "the system's setting)", unit="us", lo=-1, hi=2000000000, runtime=False)
    telemetry_budget_us: float = pfield(500.0, doc="direct telemetry: publish only if the tick has used less "
                                        "than this (the ring's record is always written)", unit="us", lo=0.0,
                                        hi=1.0e6)
    spin_every: int = pfield(20, doc="service the executor (parameters, services) every N ticks", lo=1,
                             hi=10000)
    overrun: str = pfield("skip", doc="a clocked tick that wakes one period or more late: 'skip' = go on at the "
                          "current deadline, the command held over the samples that passed (what a real actuator "
                          "gets; each is a missed tick, ring telemetry records it as held); 'replay' = run every "
                          "passed tick back to back (each costs a tick's work, so a stall grows: the behaviour "
                          "before issue 36)", choices=("skip", "replay"), runtime=False)
    source: str = pfield("sim", doc="sim: the sim plant, clocked by this loop; bridge: the CAN bridge "
                         "(the scenario's ehs_bridge section), clocked by the board's samples",
                         choices=("sim", "bridge"), runtime=False)
    start_timeout: float = pfield(2.0, doc="bridge: wait this long for the board's first sample", unit="s",
                                  lo=0.0, lo_open=True, hi=60.0, runtime=False)
    telemetry: str = pfield("direct", doc="the per-sample topics: 'direct' = published by the loop thread "
                            "(synchronous DDS, ~50 us per topic with a reader); 'ring' = one record per tick "
                            "into a shared-memory ring (~8 us) that a telemetry tap process records and/or "
                            "publishes (docs/realtime.md)", choices=("direct", "ring"), runtime=False)
    record: str = pfield("", doc="telemetry ring: the tap writes every sample to this bag directory ('' = no "
                         "bag; it must not exist yet)", runtime=False)
    record_storage: str = pfield("mcap", doc="telemetry ring: storage of the tap's bag", choices=("mcap", "sqlite3"),
                                 runtime=False)
    tap_publish: bool = pfield(True, doc="telemetry ring: the tap publishes the per-sample topics (live tools, "
                               "ros2 bag record)", runtime=False)
    tap_publish_every: int = pfield(1, doc="telemetry ring: the tap publishes every N-th sample (its bag holds "
                                    "all)", lo=1, hi=100000, runtime=False)
    tap_batch: int = pfield(20, doc="telemetry ring: the tap also publishes ehs/loop_batch, every sample in messages "
                            "of this many (what ros2 bag record -a keeps complete; 0 = none)", lo=0, hi=1000,
                            runtime=False)
    tap_wait_for_readers: float = pfield(0.0, doc="telemetry ring: the tap holds the stream until every topic it "
                                         "publishes has a reader, at most this long (ros2 bag record -a: 5)",
                                         unit="s", lo=0.0, hi=15.0, runtime=False)
    ring_slots: int = pfield(16384, doc="telemetry ring: records it holds (16384 = 16 s at 1 kHz: how far the "
                             "tap may fall behind before samples are lost, and reported)", lo=256, hi=1 << 22,
                             runtime=False)
    thresholds: TimingThresholds = pfield(TimingThresholds(), doc="diagnostic levels")

    def validate(self):
        if self.record and self.telemetry != "ring":
            from ehs_core.params import ConfigError
            raise ConfigError("record", "the loop records through its telemetry ring: set telemetry: ring")


def apply_rt(p: RtParams) -> str:
    """CPU affinity and SCHED_FIFO for the calling thread; returns a warning ('' when all applied).
    The PM QoS request (``cpu_dma_latency_us``) is :class:`CpuLatencyRequest`, held by the caller."""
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


class LoopIO(Protocol):
    """What the loop reads from and writes to (as a ros2_control hardware component's read/write)."""

    clocked: bool        # True: the loop's deadlines clock it; False: read() waits for the source's sample
    arrival: float       # sampled I/O: monotonic time [s] the last sample arrived

    def read(self, deadline: float) -> Measurement | None:
        """The next sample (clocked: now; sampled: waiting at most until ``deadline``, monotonic s)."""

    def write(self, u: float, m: Measurement | None) -> None:
        """Output ``u`` for the sample ``m`` (None: outside a tick, e.g. the safe value on a trip)."""

    def status(self) -> dict:
        """Figures for the loop's diagnostics window (empty when the I/O has none)."""

    def flush(self) -> int:
        """Drop what arrived before the loop started (a board streams all the time); returns how much."""


class SimIO:
    """The sim plant as the loop's I/O: read = measure, write = advance (clocked by the loop)."""

    clocked = True
    arrival = math.nan

    def __init__(self, plant, n_samples: int):
        self.plant = plant
        self.n = n_samples

    def read(self, deadline: float) -> Measurement:
        return self.plant.measure()

    def write(self, u: float, m: Measurement | None) -> None:
        if m is not None and self.plant.k < self.n:       # samples 0..n, as run_offline
            self.plant.advance(u)

    def status(self) -> dict:
        return {}

    def flush(self) -> int:
        return 0


class RtLoop:
    """The loop.  ``control(m) -> StackOutput`` is the controller's step; ``publish(m, out, u)``,
    ``spin()`` and ``diag(window)`` connect it to the outside (ROS); the loop owns the timing."""

    def __init__(self, io: LoopIO, control: Callable, rt: RtParams, dt: float, n_samples: int, safe_value: float,
                 publish: Callable | None = None, spin: Callable | None = None, diag: Callable | None = None,
                 on_trip: Callable | None = None, held: Callable | None = None):
        self.io = io
        self.held = held                   # held(m, u) -> StackOutput of a sample skipped in an overrun
        self.control = control
        self.rt = rt
        self.dt = dt
        self.n = n_samples
        self.stats = LoopStats(dt, rt.thresholds)
        self.publish = publish
        self.spin = spin
        self.diag = diag
        self.on_trip = on_trip
        self.safe_value = safe_value
        self.latched = ""
        self.latch_request = None          # (reason, monotonic time): latched by the next tick (request_latch)
        self.latch_latency_s = None        # the last request's: from it to the safe value written
        self.telemetry_skipped = 0
        self.stop = False
        self.windows: deque = deque(maxlen=600)     # the last 10 min of 1-s summaries (bounded memory)
        self.error = ""
        self.last_k = None
        self.samples = 0                     # ticks that had a sample (the bridge's can have none)
        self.skipped = 0                     # overrun: skip - samples that passed with the command held
        self.skip_runs = 0                   # ... in how many overruns
        self.u_out = safe_value              # the last value written (what a skipped sample holds)
        self._last_spin = 0

    @classmethod
    def offline(cls, plant_cfg, ctrl_cfg, rt: RtParams = RtParams()) -> "RtLoop":
        """The loop on the sim plant and a bare control stack (no ROS): for tests and the bench."""
        from .plant import PlantSimulator
        from .stack import ControlStack
        stack = ControlStack(ctrl_cfg)
        dt = ctrl_cfg.run.dt
        n = int(round((rt.seconds or ctrl_cfg.run.duration) / dt))
        loop = cls(SimIO(PlantSimulator(plant_cfg), n), stack.step, rt, dt, n, ctrl_cfg.output.safe_value,
                   held=stack.held_output)
        loop.stack = stack
        return loop

    def run(self) -> dict:
        self.rss = {"start": rss_mb()}
        gc.collect()
        gc.freeze()
        gc_was = gc.isenabled()
        gc.disable()
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        c0 = time.thread_time()
        w0 = time.monotonic()
        try:
            if self.io.clocked:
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
        self.rss["end"] = rss_mb()
        tot.update(rss_mb_start=self.rss["start"], rss_mb_60s=self.rss.get("60s", math.nan),
                   rss_mb_end=self.rss["end"])
        tot.update(seconds=wall, rate_hz=tot["ticks"] / wall if wall else math.nan, cpu_pct=100.0 * cpu / wall,
                   loop_thread_cpu_pct=100.0 * thread_cpu / wall,
                   telemetry_skipped=self.telemetry_skipped, latched=self.latched, error=self.error,
                   samples=self.samples, overrun_skipped=self.skipped, overrun_skips=self.skip_runs)
        return tot

    def apply(self, rt: RtParams) -> None:
        """New (validated) loop parameters from the next tick on: the telemetry budget, how often the
        executor is served and the diagnostic thresholds (the rest are read-only)."""
        self.rt = rt
        self.stats.th = rt.thresholds

    def request_latch(self, reason: str, t_request: float) -> None:
        """Latch the loop from another thread (an e-stop served on its own thread: ehs_ros.direct_service):
        the next tick writes the safe value and calls ``on_trip``; ``latch_latency_s`` is then the time from
        ``t_request`` (monotonic) to that write.  The tick, not this thread, writes: no race with the loop's
        own write."""
        self.latch_request = (reason, t_request)

    def clear_latch(self) -> str:
        """Clear the consecutive-miss latch (a reset service); returns what was latched."""
        was, self.latched = self.latched, ""
        self.stats.consecutive = 0
        return was

    # one tick after the read: estimate + control -> write -> telemetry -> stats -> services
    def _tick(self, k: int, m, t_wake: float, t1: float, lateness: float, mono) -> None:
        self.last_k = m.k
        self.samples += 1
        out = self.control(m)                                    # estimate + control
        u = out.command.u
        request = self.latch_request
        if request is not None:
            self.latch_request = None
            if not self.latched:
                self.latched = request[0]
        if self.latched:
            u = self.safe_value
        t2 = mono()
        self.io.write(u, m)                                      # write
        self.u_out = u
        t3 = mono()
        if request is not None:
            self.latch_latency_s = t3 - request[1]
            if self.on_trip is not None and self.latched == request[0]:
                self.on_trip(self.latched)
        tel = 0.0
        if self.publish is not None:
            # the ring's record is cheap and the bag must hold every sample: only direct DDS telemetry
            # is shed when the tick is late (telemetry_budget_us, read each tick: a live parameter)
            if self.rt.telemetry == "ring" or t3 - t_wake < self.rt.telemetry_budget_us * 1e-6:
                self.publish(m, out, u)
                tel = mono() - t3
            else:
                self.telemetry_skipped += 1
        self._account(k, lateness, {"read": t1 - t_wake, "estimate_control": t2 - t1, "write": t3 - t2,
                                    "telemetry": tel}, mono() - t_wake)
        self._maybe_spin(k, mono() - t_wake)

    def _maybe_spin(self, k: int, busy: float) -> None:
        """Serve the executor (parameters, services: the e-stop among them) every ``spin_every`` ticks
        when the tick has time left in its period, and at the latest every 10 x ``spin_every`` ticks
        whatever the load, so that no setting (a zero telemetry budget) can starve the services.
        Counted in samples since the last spin, not by k's multiples: an overrun's skip may jump them."""
        if self.spin is None:
            return
        since = k - self._last_spin
        if since >= self.rt.spin_every and (busy < self.dt or since >= 10 * self.rt.spin_every):
            self._last_spin = k
            self.spin()

    def _check_trip(self, k: int) -> None:
        if self.stats.tripped and not self.latched:
            self.latched = f"{self.stats.trip_reason()} at sample {k}: output at its safe value"
            self.io.write(self.safe_value, None)
            self.u_out = self.safe_value
            if self.on_trip is not None:
                self.on_trip(self.latched)

    def _skip(self, k: int, n: int, lateness: float, mono) -> None:
        """overrun: skip - samples k .. k+n-1 passed while the loop stalled: each is a missed tick, read and
        written with the command held (the last value written: what a real actuator holds over a stall, and
        what the sim plant integrates) - or the safe value from the sample whose miss trips the latch on -,
        and goes to ring telemetry as held (its estimates NaN: the observers never saw it; they see the next
        sample with the true interval)."""
        io, stats = self.io, self.stats
        ring = self.publish is not None and self.held is not None and self.rt.telemetry == "ring"
        for j in range(k, k + n):
            stats.skip(lateness if j == k else None)     # the stall's lateness, once
            self._check_trip(j)                   # the latch writes the safe value and sets u_out to it
            u = self.u_out
            m = io.read(mono())
            io.write(u, m)
            if ring:
                self.publish(m, self.held(m, u), u)
            elif self.publish is not None:
                self.telemetry_skipped += 1
        self.skipped += n
        self.skip_runs += 1

    def _account(self, k: int, lateness: float, stages: dict, busy: float) -> None:
        missed = self.stats.tick(lateness, stages, busy)
        if missed:
            self._check_trip(k)
        if k * self.dt >= self._next_diag:
            self._next_diag += 1.0
            w = self.stats.window()
            w.update(telemetry_skipped=self.telemetry_skipped, latched=self.latched, rss_mb=rss_mb())
            if self._next_diag > 60.0 and "60s" not in self.rss:
                self.rss["60s"] = w["rss_mb"]          # an endurance run's growth is counted from here
            w.update(self.io.status())
            self.windows.append(w)
            if self.diag is not None:
                self.diag(w)

    def _run_clocked(self) -> None:
        sleeper = Sleeper()
        period = int(round(self.dt * 1e9))
        start = time.monotonic_ns() + 2 * period
        self._next_diag = 1.0
        mono = time.monotonic
        read = self.io.read
        skip = self.rt.overrun == "skip"
        k = 0
        while k <= self.n and not self.stop:
            deadline = start + k * period
            sleeper.until(deadline)
            t_wake = mono()
            lateness = t_wake - deadline * 1e-9
            while skip and k and lateness >= self.dt and k < self.n:
                # the deadlines k .. k+behind-1 have passed: those samples go by with the command held and
                # this tick serves the current one, as late as the stall's remainder (sample 0 is always
                # controlled: the command a skip holds is the controller's).  The tick is timed from the
                # skip's end: its work is not the tick's, and a skip that took a period itself skips again
                behind = min(int(lateness / self.dt), self.n - k)
                self._skip(k, behind, lateness, mono)
                k += behind
                t_wake = mono()
                lateness = t_wake - (start + k * period) * 1e-9
            m = read(t_wake)                                     # read
            self._tick(k, m, t_wake, mono(), lateness, mono)
            k += 1

    def _run_sampled(self) -> None:
        io, dt = self.io, self.dt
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
                self._tick(k, m, t_wake, mono(), lateness, mono)
            else:                                                # no sample within two periods
                lateness = mono() - expected
                expected += dt
                self._account(k, lateness, {}, 0.0)
                self._maybe_spin(k, 0.0)                         # services and diagnostics go on without samples
            k += 1
            m = io.read(expected + dt)


_PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 2 ** 20 if hasattr(os, "sysconf") else 4096 / 2 ** 20


def rss_mb() -> float:
    """Resident memory of this process [MiB] (/proc/self/statm; NaN where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * _PAGE_MB
    except (OSError, ValueError, IndexError):
        return math.nan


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
