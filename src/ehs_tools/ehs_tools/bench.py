"""Timing benchmark of this machine (figures, not a pass/fail test suite).

    ./ehs bench [--seconds N] [--scenario S.yaml] [--json]

1. the composed real-time loop (ehs_bringup.rt_loop: sim plant + observer + controller in
   one process) for N seconds at 1 kHz, each run in a fresh process, and meanwhile a bare
   sleeping loop with no work and no ROS in a process of its own: the machine's own noise over
   the same seconds.  No reader is attached, so no telemetry is built (rt_loop skips topics
   without a matched reader); then the same loop with a process reading all four telemetry
   topics (as a bag recorder would), and the bridge + bench emulator loop (the board's samples
   clock it);
2. the per-step cost [us] of every observer + controller pair of the shipped scenarios
   (ControlStack.step only, plant excluded);
3. lockstep over topics across two processes (plant_node + controller_node), steps/s, unpinned
   and with both processes on one CPU at SCHED_BATCH (median of 3 each), and the same two
   processes in real time: the share of commands later than the next tick;
4. the offline batch (ehs_runtime.batch) of the ESO-based scenarios of Ch. 3-5 (valve plant; the
   checked figure) and of Ch. 7 (EHA, 8 RK4 sub-steps; reported), steps/s, on CPython and on
   PyPy where ./ehs setup made a PyPy venv (same source; the digests must agree).

Each figure is printed beside its target (issue 7).  On the bench PC run the same
command; pass ``--rt-priority 80 --cpu 1`` to measure the loop at SCHED_FIFO.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path

from ehs_core import jsonio
from ehs_core.files import find_config
from ehs_runtime.scenario import load_scenario
from ehs_runtime.timing import percentile

DEFAULT = "scenarios/ch4_slow_desmo_bc.yaml"
BRIDGE = "scenarios/hw_emulated_rt_ch6a_esmobc.yaml"
TARGETS = {"loop_latency_p50_us": 100.0, "loop_latency_p99_us": 500.0, "loop_missed_pct": 1.0, "loop_cpu_pct": 30.0,
           "step_us": 50.0, "nn_step_us": 200.0, "lockstep_steps_per_s": 4000.0, "offline_steps_per_s": 100000.0}


def no_own_trip(r: dict, bare: dict) -> bool:
    """A latch of the missed-tick trip is the loop's fault only if the bare loop beside it did not see as
    long a stall (TimingThresholds.max_consecutive_misses) or as dense a run of misses
    (miss_rate_trip_pct over miss_rate_ticks) too - the loop's own thresholds."""
    from ehs_runtime.timing import TimingThresholds
    th = TimingThresholds()
    return not r.get("latched") or bare.get("max_consecutive_missed", 0) >= th.max_consecutive_misses or \
        bare.get("max_miss_rate_pct", 0.0) >= th.miss_rate_trip_pct


def composed(scenario: str, seconds: float, prio: int, cpu: int, source: str = "sim", reader: bool = False,
             rt_extra: dict | None = None, board_process: bool = False) -> dict:
    """ehs_bringup.rt_loop on ``scenario`` in a fresh process (each run starts from a clean DDS
    state; a second composed run in the same process measured up to 2x slower telemetry here).
    ``reader``: another process subscribes to the loop's telemetry meanwhile, as a bag recorder
    would; its message counts come back under ``telemetry_received``.  ``board_process`` (source
    bridge): the emulated board runs as its own process (bench_emulator) on a ``loopcan`` channel,
    as a real board is its own computer, instead of a thread of the loop's process."""
    import json
    import subprocess
    code = ("import json, sys; from ehs_tools.bench import composed_here; from ehs_core import jsonio; "
            "print(jsonio.dumps(composed_here(*json.loads(sys.argv[1]))))")
    with _board(scenario, seconds, cpu, board_process) as nodes_extra:
        r = subprocess.run([sys.executable, "-c", code, json.dumps([scenario, seconds, prio, cpu, source, reader,
                                                                    rt_extra or {}, nodes_extra])],
                           stdout=subprocess.PIPE, text=True, timeout=seconds + 120)     # its log: our stderr
    if r.returncode != 0:
        raise RuntimeError(f"composed loop run on {scenario} failed (exit {r.returncode}; its log is above)")
    return _last_json(r.stdout)


@contextlib.contextmanager
def _board(scenario: str, seconds: float, cpu: int, enabled: bool):
    """The emulated board as its own process on a fresh loopcan channel (``enabled``), for as long as
    the block runs; yields the parameter overrides that point the loop's bridge at it."""
    if not enabled:
        yield {}
        return
    import subprocess
    import uuid

    from . import procs
    channel = f"bench_{uuid.uuid4().hex[:8]}"
    # it streams from its start: long enough to outlast the loop's start-up and run
    p = subprocess.Popen([procs.executable("ehs_hw_bridge", "bench_emulator"), scenario, "--interface", "loopcan",
                          "--channel", channel, "--realtime", "--seconds", str(seconds + 120.0)],
                         preexec_fn=_off_loop_cpu(cpu))
    try:
        yield {"ehs_bridge": {"can": {"interface": "loopcan", "channel": channel}, "emulator": {"enabled": False}}}
    finally:
        p.terminate()
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()


def _last_json(out: str):
    """The JSON a helper process printed as its last line."""
    import json
    return json.loads(out.strip().splitlines()[-1])


def _off_loop_cpu(loop_cpu: int):
    """preexec_fn keeping a helper process off the loop's CPU when the loop is pinned (else None)."""
    from . import procs
    cpus = os.sched_getaffinity(0) - {loop_cpu}
    return procs.preexec(procs.RtOptions(cpus=tuple(sorted(cpus)))) if loop_cpu >= 0 and cpus else None


def composed_here(scenario: str, seconds: float, prio: int, cpu: int, source: str = "sim",
                  reader: bool = False, rt_extra: dict | None = None, nodes_extra: dict | None = None) -> dict:
    """The composed loop in this process (rclpy initialised and shut down here).  ``nodes_extra``:
    parameter overrides of the other nodes ({node: {parameter tree}})."""
    import json

    import yaml

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_bringup.rt_loop import compose_and_run, synchronous_publishing
    synchronous_publishing()
    from ehs_runtime.scenario import load_scenario
    # the scenario is lengthened to the run: after run.duration its plant would hold its last sample,
    # and the controller would sit in its safe state (stale samples) for the rest of the run
    longer = seconds > load_scenario(scenario).plant.run.duration
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        pm = int(os.environ.get("EHS_BENCH_CPU_DMA_LATENCY_US", "-1"))    # ./ehs bench --cpu-dma-latency
        f.write(f"ehs_rt:\n  ros__parameters:\n    seconds: {seconds}\n    fifo_priority: {prio}\n    cpu: {cpu}\n"
                f"    source: {source}\n    cpu_dma_latency_us: {pm}\n" + "".join(f"    {k}: {json.dumps(v)}\n" for k, v in (rt_extra or {}).items())
                + (f"/**:\n  ros__parameters:\n    run:\n      duration: {seconds}\n" if longer else "")
                + (yaml.safe_dump({n: {"ros__parameters": v} for n, v in nodes_extra.items()}) if nodes_extra else ""))
        rt_file = f.name
    rd = start_reader(cpu) if reader else None
    counts = None
    rclpy.init(args=["--ros-args", "--params-file", scenario, "--params-file", rt_file],
               signal_handler_options=SignalHandlerOptions.NO)
    sys.argv[1:] = ["--ros-args", "--params-file", scenario]      # what the tap stores as the bag's scenario
    try:
        res = compose_and_run(wait_for_readers=rd is not None)
    finally:
        rclpy.shutdown()
        os.unlink(rt_file)
        if rd is not None:
            counts = stop_reader(rd)
    if rd is not None:
        res["telemetry_received"] = counts
    return res


def proc_rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` [MiB] (/proc/PID/status VmRSS; NaN once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return math.nan


class ShadowObservers:
    """Shadow observer nodes (ehs_observers observer_node, one per type, labelled ``soak_<type>``) on the
    topics the loop's telemetry tap publishes, for as long as the block runs; their resident memory is
    sampled every 0.5 s from outside (at the start, 60 s in, at the end), and on the way out each is
    stopped (SIGINT) and its log read for the last sample it estimated and any sample it refused."""

    def __init__(self, scenario: str, types, loop_cpu: int, log_dir: str):
        self.scenario, self.types, self.cpu, self.dir = scenario, tuple(types), loop_cpu, Path(log_dir)
        self.procs, self.rss, self.t0 = [], [], None

    def __enter__(self):
        import subprocess
        import threading

        from . import procs
        for t in self.types:
            log = open(self.dir / f"observer_{t}.log", "w")
            self.procs.append(subprocess.Popen(
                [procs.executable("ehs_observers", "observer_node"), "--ros-args", "--params-file", self.scenario,
                 "-r", f"__node:=soak_{t}", "-p", f"observer.type:={t}", "-p", f"name:=soak_{t}",
                 "-p", "run.mode:=realtime"], stdout=log, stderr=subprocess.STDOUT,
                preexec_fn=_off_loop_cpu(self.cpu)))
            log.close()
            self.rss.append({"start": math.nan, "60s": math.nan, "end": math.nan})
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._sample, daemon=True)
        self._th.start()
        return self

    def _sample(self):
        while not self._stop.wait(0.5):
            for p, r in zip(self.procs, self.rss):
                v = proc_rss_mb(p.pid)
                if math.isfinite(v):
                    r["start"] = v if not math.isfinite(r["start"]) else r["start"]
                    if time.monotonic() - self.t0 >= 60.0 and not math.isfinite(r["60s"]):
                        r["60s"] = v
                    r["end"] = v

    def __exit__(self, *exc):
        import subprocess
        self._stop.set()
        self._th.join(timeout=5)
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(2)
        self.results = []
        for t, p, r in zip(self.types, self.procs, self.rss):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            text = (self.dir / f"observer_{t}.log").read_text(errors="replace")
            last = re.findall(r"published the estimates up to sample (\d+|None)", text)
            self.results.append({"type": t, "exit": p.returncode, "rss_mb_start": r["start"],
                                 "rss_mb_60s": r["60s"], "rss_mb_end": r["end"],
                                 "rss_growth_after_60s_mb": r["end"] - r["60s"],
                                 "last_sample": int(last[-1]) if last and last[-1] != "None" else None,
                                 "refused": [ln.split("]: ", 1)[-1] for ln in text.splitlines()
                                             if "not estimated on" in ln][:5],
                                 "errors": [ln for ln in text.splitlines() if "[ERROR]" in ln or "Traceback" in ln][:5]})
        return False


def recorded(scenario: str, seconds: float, prio: int, cpu: int, source: str = "sim", stock: bool = False,
             board_process: bool = False, observers=(), rt: dict | None = None) -> dict:
    """The composed loop recorded to an MCAP bag through its telemetry ring, with the bare loop beside
    it; the bag is read back afterwards and its samples counted.  ``stock``: the stock ``ros2 bag
    record -a`` records the topics the tap publishes, instead of the tap's own bag.  ``board_process``:
    see :func:`composed`.  ``observers``: observer types run as shadow observer nodes on the topics the
    tap then publishes too (:class:`ShadowObservers`; their figures under ``observers``)."""
    import shutil
    import subprocess
    from ehs_record import bagio
    with tempfile.TemporaryDirectory() as d:
        bag = Path(d) / "bag"
        rec = None
        extra = {"telemetry": "ring", "tap_publish": False, "record": str(bag), **(rt or {})}
        if observers:          # the tap publishes for them as well, and waits for their readers first
            extra.update(tap_publish=True, tap_wait_for_readers=10.0)
        shadows = ShadowObservers(scenario, observers, cpu, d) if observers else contextlib.nullcontext()
        if stock:
            ros2 = shutil.which("ros2")
            if ros2 is None:
                return {"skipped": "the ros2 CLI (rosbag2) is not installed here"}
            extra = {"telemetry": "ring", "tap_publish": True, "tap_wait_for_readers": 10.0}
            rec = subprocess.Popen([ros2, "bag", "record", "-a", "-o", str(bag), "-s", "mcap"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   preexec_fn=_off_loop_cpu(cpu))
        bare_proc = bare_beside(seconds, cpu)
        try:
            with shadows:
                loop = composed(scenario, seconds, prio, cpu, source, rt_extra=extra, board_process=board_process)
        finally:
            if rec is not None:
                rec.send_signal(2)
                rec.wait(timeout=60)
        if observers:
            loop["observers"] = shadows.results
        bare = bare_result(bare_proc, seconds)
        try:
            run = bagio.read_run(bag)
            ks = run.k
            gaps = bagio.gaps(ks, first=ks[0] if ks else 0)   # a board's counter need not start at 0
            # every sample the loop passed: the ones it computed and the ones an overrun skipped, held
            expected = loop["samples"] + loop.get("overrun_skipped", 0)
            loop["bag"] = {"samples": len(ks), "expected": expected, "missing": sum(b - a + 1 for a, b in gaps),
                           "gaps": bagio.gaps_text(gaps), "complete": len(ks) == expected and not gaps,
                           "topics": run.topics}
        except bagio.BagError as e:
            loop["bag"] = {"error": str(e), "complete": False}
    loop["tap_cpu_pct"] = 100.0 * loop.get("tap_cpu_s", math.nan) / loop["seconds"] if loop.get("seconds") else math.nan
    loop["bare"] = bare
    return loop


def recorded_line(name: str, r: dict) -> str:
    if "skipped" in r:
        return f"{name}: skipped ({r['skipped']})"
    b, bare = r.get("bag", {}), r["bare"]
    bag = (f"bag {b['samples']}/{b['expected']} samples" + (f", missing {b['missing']}: {b['gaps']}" if b.get("missing")
                                                             else ", none missing")) if "samples" in b else \
        f"bag unreadable: {b.get('error')}"
    return (f"{name} ({r['seconds']:.0f} s): missed {r['missed']} ({r['missed_pct']:.2f} %; bare loop "
            f"{bare['missed_pct']:.2f} %), max in a row {r['max_consecutive_missed']}; CPU loop thread "
            f"{r['loop_thread_cpu_pct']:.1f} %, process {r['cpu_pct']:.1f} %, tap {r.get('tap_cpu_pct', math.nan):.1f} %;"
            f" record p50/p99 {r.get('telemetry_p50_us', math.nan):.0f}/{r.get('telemetry_p99_us', math.nan):.0f} us; "
            f"RSS {r.get('rss_mb_start', math.nan):.1f} -> {r.get('rss_mb_end', math.nan):.1f} MB; {bag}"
            + (f"; LATCHED: {r['latched']}" if r.get("latched") else ""))


SOAK_OBSERVERS = ("eso", "levant")
SOAK_LATCH_OFF = 100000          # ehs_rt.thresholds.max_consecutive_misses of a soak


def soak(scenario: str, seconds: float, prio: int, cpu: int, as_json: bool, observers=SOAK_OBSERVERS) -> int:
    """./ehs bench --soak: the recorded composed loop for ``seconds``, with shadow observer nodes of
    ``observers`` on the topics its tap publishes; the resident memory of each process (at most 10 MB
    growth after the first minute) and the bag (every sample the loop passed).  Exit 0 when every
    figure meets its target, 1 when one misses."""
    # a stall of the machine must not latch the loop for the rest of an hour (its controller would sit in
    # the safe state, a lighter load than the one soaked): the latch is off, the misses are counted
    r = recorded(scenario, seconds, prio, cpu, observers=observers,
                 rt={"thresholds": {"max_consecutive_misses": SOAK_LATCH_OFF, "miss_rate_trip_pct": 0.0}})
    num = lambda v: math.nan if v is None else v        # noqa: E731 - NaN comes back from JSON as null
    growth = num(r.get("rss_mb_end")) - num(r.get("rss_mb_60s"))
    r["rss_growth_after_60s_mb"] = growth
    checks = {"rss_growth_after_60s_mb (<= 10)": {"value": growth, "meets_target": growth <= 10.0},
              "bag: every sample the loop passed": {"value": r.get("bag", {}).get("missing"),
                                                    "meets_target": bool(r.get("bag", {}).get("complete"))}}
    last = r["samples"] + r.get("overrun_skipped", 0) - 1
    for o in r.get("observers", []):
        g = num(o["rss_growth_after_60s_mb"])
        checks[f"observer {o['type']}: rss_growth_after_60s_mb (<= 10)"] = {"value": g, "meets_target": g <= 10.0}
        # a shadow observer is off the loop's clock: it may lose a sample by design, but it must keep up
        checks[f"observer {o['type']}: estimated to the run's end, no error"] = {
            "value": o["last_sample"], "meets_target": o["last_sample"] is not None and
            o["last_sample"] >= last - 1000 and not o["errors"]}
    ok = all(c["meets_target"] for c in checks.values())
    if as_json:
        print(jsonio.dumps({"soak": r, "checks": checks}, indent=2, default=str))
        return 0 if ok else 1
    print(recorded_line(f"soak {Path(scenario).stem}", r) + f" (the missed-tick latch off: "
          f"max_consecutive_misses {SOAK_LATCH_OFF}, miss_rate_trip_pct 0)")
    print(f"resident memory: start {num(r.get('rss_mb_start')):.1f} MB, after 60 s "
          f"{num(r.get('rss_mb_60s')):.1f} MB, end {num(r.get('rss_mb_end')):.1f} MB: growth after the "
          f"first minute {growth:.2f} MB ({'meets' if growth <= 10.0 else 'MISSES'} the 10 MB target)")
    for o in r.get("observers", []):
        print(f"shadow observer {o['type']}: estimated up to sample {o['last_sample']} of the loop's {last}, "
              f"exit {o['exit']}; resident memory {num(o['rss_mb_start']):.1f} -> {num(o['rss_mb_60s']):.1f} (60 s) "
              f"-> {num(o['rss_mb_end']):.1f} MB: growth after the first minute "
              f"{num(o['rss_growth_after_60s_mb']):.2f} MB" + (f"; refused: {o['refused']}" if o["refused"] else "")
              + (f"; ERRORS: {o['errors']}" if o["errors"] else ""))
    print("soak: " + ("every figure meets its target" if ok else
                      "MISSED: " + ", ".join(k for k, c in checks.items() if not c["meets_target"])))
    return 0 if ok else 1


def telemetry_reader() -> None:
    """A process that subscribes to the loop's four telemetry topics and, on SIGINT, prints how many
    messages each got (what a bag recorder does, without the disk); ``ready`` once subscribed."""
    import json
    import signal

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from ehs_msgs.msg import ActuatorCommand, ControllerState, PlantTruth, SensorState
    from ehs_ros import topics
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("ehs_bench_reader")
    counts = {}

    def sub(t, name):
        counts[name] = 0
        node.create_subscription(t, name, lambda m: counts.__setitem__(name, counts[name] + 1), topics.TELEMETRY)
    for t, name in ((SensorState, topics.SENSOR_STATE), (ActuatorCommand, topics.COMMAND),
                    (ControllerState, topics.CONTROLLER_STATE), (PlantTruth, topics.TRUTH)):
        sub(t, name)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    ex = EventsExecutor()
    ex.add_node(node)
    print("ready", flush=True)
    while not stop:
        ex.spin_once(timeout_sec=0.05)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:          # drain what is still in flight
        ex.spin_once(timeout_sec=0.05)
    print(json.dumps(counts), flush=True)


def start_reader(loop_cpu: int):
    """A subscriber to the loop's telemetry in its own process (what a bag recorder does), off the
    loop's CPU when it is pinned; returns the process once its readers exist."""
    import subprocess
    p = subprocess.Popen([sys.executable, "-c", "from ehs_tools.bench import telemetry_reader; telemetry_reader()"],
                         stdout=subprocess.PIPE, text=True,
                         preexec_fn=_off_loop_cpu(loop_cpu))
    if p.stdout.readline().strip() != "ready":
        raise RuntimeError("the telemetry reader did not start")
    return p


def stop_reader(p) -> dict:
    p.send_signal(2)
    out, _ = p.communicate(timeout=60)
    return _last_json(out)


CLI_CLIENT = r"""
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from lifecycle_msgs.srv import GetState
node_name, calls, param, value, lifecycle = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4]), sys.argv[5]
v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
asks = [("get", GetParameters, "get_parameters", GetParameters.Request(names=[param])),
        ("set", SetParameters, "set_parameters", SetParameters.Request(parameters=[Parameter(name=param, value=v)])),
        ("list", ListParameters, "list_parameters", ListParameters.Request()),
        ("dump", DescribeParameters, "describe_parameters", DescribeParameters.Request(names=[param]))]
if lifecycle:
    asks.append(("lifecycle_get", GetState, "/" + lifecycle.strip("/") + "/get_state", GetState.Request()))
out = {a[0]: {"answered": 0, "lost": 0, "max_ms": 0.0} for a in asks}
t_end = time.monotonic() + float(sys.argv[6])
for i in range(calls):
    for what, srv, name, req in asks:
        # a fresh context is a fresh DDS participant: what a `ros2 param ...` process is to the node
        ctx = rclpy.Context(); rclpy.init(context=ctx)
        n = rclpy.create_node(f"ehs_cli_{what}_{i}", context=ctx)
        ex = SingleThreadedExecutor(context=ctx); ex.add_node(n)
        cl = n.create_client(srv, name if name.startswith("/") else f"/{node_name}/{name}")
        t0 = time.monotonic()
        ok = cl.wait_for_service(timeout_sec=10.0)
        f = cl.call_async(req) if ok else None
        while f is not None and not f.done() and time.monotonic() - t0 < 10.0:
            ex.spin_once(timeout_sec=0.05)
        if f is not None and f.done():
            out[what]["answered"] += 1
            out[what]["max_ms"] = max(out[what]["max_ms"], (time.monotonic() - t0) * 1e3)
        else:
            out[what]["lost"] += 1
        ex.shutdown(); n.destroy_node(); rclpy.shutdown(context=ctx)
    print(json.dumps(out), flush=True)      # after every round: a client stopped at the run's end still tells
    if time.monotonic() > t_end:
        break
"""


def cli_calls(scenario: str, seconds: float, calls: int, prio: int, cpu: int, relay: bool,
              source: str = "sim") -> dict:
    """The composed loop while another process makes ``calls`` rounds of stock-CLI-like service calls
    (param get / set / list / describe, and lifecycle get_state of the bridge), each from a fresh DDS
    participant as every ``ros2`` command is; the bare loop beside it.  ``relay`` False: the services are
    left to the executor (EHS_SERVICE_RELAY=0), as before issue 36's item 4 - rclpy then holds the GIL
    while rmw_fastrtps waits up to 100 ms for each new client."""
    import json
    import subprocess
    import threading
    from ehs_bringup.rt_loop import RT_NODE
    old = os.environ.get("EHS_SERVICE_RELAY")
    os.environ["EHS_SERVICE_RELAY"] = "1" if relay else "0"
    lifecycle = "/ehs_bridge" if source == "bridge" else ""
    client = subprocess.Popen([sys.executable, "-c", CLI_CLIENT, RT_NODE, str(calls), "telemetry_budget_us",
                               "500.0", lifecycle, str(seconds - 2.0)], stdout=subprocess.PIPE, text=True,
                              preexec_fn=_off_loop_cpu(cpu))
    got = {}
    th = threading.Thread(target=lambda: got.update(out=client.communicate(timeout=seconds + 180)[0]))
    th.start()
    try:
        bare_proc = bare_beside(seconds, cpu)
        loop = composed(scenario, seconds, prio, cpu, source)
        bare = bare_result(bare_proc, seconds)
    finally:
        if old is None:
            os.environ.pop("EHS_SERVICE_RELAY", None)
        else:
            os.environ["EHS_SERVICE_RELAY"] = old
        if client.poll() is None:
            client.terminate()
        th.join(timeout=60)
    try:
        asked = _last_json(got.get("out") or "")
    except (ValueError, IndexError):
        asked = {}
    return {"relay": relay, "source": source, "calls": asked, "loop": loop, "bare": bare}


def cli_line(r: dict) -> str:
    lp, b = r["loop"], r["bare"]
    asked = ", ".join(f"{k} {v['answered']}/{v['answered'] + v['lost']} (max {v['max_ms']:.0f} ms)"
                      for k, v in r["calls"].items())
    return (f"services {'relayed (GIL free through rmw)' if r['relay'] else 'on the executor (rclpy)'}, "
            f"{r['source']}: loop latency max {lp['latency_max_us'] / 1e3:.1f} ms, jitter max "
            f"{lp['jitter_max_us'] / 1e3:.1f} ms, missed {lp['missed']} (max {lp['max_consecutive_missed']} in a row)"
            f"{', LATCHED: ' + str(lp.get('latched_fault') or lp.get('latched')) if lp.get('latched') else ''}; "
            f"bare loop jitter max {b['jitter_max_us'] / 1e3:.1f} ms; calls: {asked}")


def bare_beside(seconds: float, loop_cpu: int):
    """The bare loop in its own process while the composed loop runs (started first, same
    length): both see the same stalls of the VM, so "2x the bare loop in the same run" compares
    like with like.  When the loop is pinned the bare loop shares its CPU (at normal priority: a
    SCHED_FIFO loop preempts it): a VM stalls one vCPU at a time, and a bare loop on the other
    vCPU saw none of a 34-ms stall that tripped the loop."""
    import subprocess

    from . import procs
    code = ("import json, sys; from ehs_runtime.rt import bare_loop; "
            "print(json.dumps(bare_loop(float(sys.argv[1]))))")
    pin = procs.preexec(procs.RtOptions(cpus=(loop_cpu,))) if loop_cpu >= 0 else None
    return subprocess.Popen([sys.executable, "-c", code, str(seconds)], stdout=subprocess.PIPE, text=True,
                            preexec_fn=pin)


def bare_result(proc, seconds: float) -> dict:
    out, _ = proc.communicate(timeout=seconds + 60)
    if proc.returncode != 0:
        raise RuntimeError(f"the bare loop process failed (exit {proc.returncode})")
    return _last_json(out)


from .reproduce import explicit_forms  # noqa: E402  (the explicit sampled-data forms)


def step_costs(n: int = 1000) -> list:
    """ControlStack.step per sample, for every shipped scenario's observer + controller: median
    (the step's own cost, checked against the target), mean and p99 (these include the VM's
    preemptions: one 10-ms steal in 1,000 samples adds 10 us to the mean)."""
    from ehs_runtime.plant import PlantSimulator
    from ehs_runtime.stack import ControlStack
    rows, seen = [], set()
    for f in sorted(Path(find_config("scenarios")).glob("*.yaml")):
        if f.name.startswith(("hw_", "bench_")):
            continue
        scn = load_scenario(str(f))
        c = scn.controller
        key = (c.controller_type, c.observer_type, c.nominal.type)
        if key in seen:
            continue
        seen.add(key)
        # the scenario's own (best) sampled-data forms, and the explicit ones where they differ (docs/sampled.md)
        variants = [scn] + ([explicit_forms(scn)] if explicit_forms(scn) != scn else [])
        for v in variants:
            c = v.controller
            plant, stack = PlantSimulator(v.plant), ControlStack(c)
            times = []
            for _ in range(n):
                m = plant.measure()
                t0 = time.perf_counter()
                out = stack.step(m)
                times.append(time.perf_counter() - t0)
                plant.advance(out.command.u)
            tail = times[n // 10:]
            rows.append({"controller": c.controller_type, "observer": c.observer_type, "model": c.nominal.type,
                         "discretization": getattr(c.observer_params, "discretization", ""),
                         "scenario": f.stem, "median_us": 1e6 * percentile(tail, 50),
                         "mean_us": 1e6 * sum(tail) / len(tail), "p99_us": 1e6 * percentile(tail, 99)})
    return rows


def _two_processes(seconds: float, mode: str, cpu: int | None = None, tuned: bool = False) -> str:
    """plant_node + controller_node as ``ros2 run`` starts them, on ch5_slow_pid cut to ``seconds``
    in ``mode`` (lockstep | realtime), on a private ROS domain; returns the plant's log.
    ``tuned`` (real time): the bench PC's settings of docs/realtime.md - plant on CPU 0 and
    controller on CPU 1 at SCHED_FIFO 80, the plant holding cpu_dma_latency 0 us."""
    import yaml

    from . import procs
    from .experiment import isolate_graph
    isolate_graph(lambda s: None)
    doc = yaml.safe_load(open(find_config("scenarios/ch5_slow_pid.yaml")))
    doc["/**"]["ros__parameters"]["run"].update(duration=seconds, window_t0=seconds / 2, window_t1=seconds,
                                                mode=mode)
    popts = copts = procs.RtOptions()
    if cpu is not None:
        # co-located: one CPU and SCHED_BATCH (procs.RtOptions: no wake-up preemption mid-publish)
        popts = copts = procs.RtOptions(cpus=(cpu,), batch=True)
    elif tuned:
        popts, copts = _tuned_options()
        doc["ehs_plant"]["ros__parameters"].setdefault("lockstep", {})["cpu_dma_latency_us"] = 0
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "s.yaml"
        f.write_text(yaml.safe_dump(doc))
        args = ["--ros-args", "--params-file", str(f)]
        p = procs.start("ehs_plant_sim", "plant_node", args, Path(d) / "p.log", popts)
        c = procs.start("ehs_controllers", "controller_node", args, Path(d) / "c.log", copts)
        p.wait(timeout=120)
        if mode != "lockstep":
            c.send_signal(2)              # in real time the controller does not end the run itself
        c.wait(timeout=30)
        return (Path(d) / "p.log").read_text()


def lockstep_rate(seconds: float = 5.0, cpu: int | None = None) -> float:
    """Lockstep over topics across the two processes: the plant's steps/s.  ``cpu``: both processes
    pinned to that one CPU at SCHED_BATCH (lockstep is a strict ping-pong, so co-locating them
    removes the cross-CPU wake-up from every hop; notes in docs/realtime.md)."""
    m = re.findall(r"(\d+) steps/s", _two_processes(seconds, "lockstep", cpu))
    return float(m[-1]) if m else math.nan


def _tuned_options():
    """(plant, controller) scheduling of the tuned separate-process run (docs/realtime.md)."""
    from . import procs
    return (procs.RtOptions(cpus=(0,), fifo_priority=80), procs.RtOptions(cpus=(1,), fifo_priority=80))


def separate_processes_realtime(seconds: float = 5.0, tuned: bool = False) -> dict:
    """The same two processes in real time at 1 kHz: the share of samples whose command came
    later than the next tick (the plant holds the last one).  ``tuned``: as a bench PC runs them
    (:func:`_two_processes`); what could not be applied here is in ``warning``."""
    from . import procs
    warning = ""
    if tuned:
        from ehs_runtime.rt import CpuLatencyRequest
        with CpuLatencyRequest(0) as pm:
            warnings = [procs.rt_check(o) for o in _tuned_options()] + [pm.warning]
        warning = "; ".join(dict.fromkeys(w for w in warnings if w))
    # the bare loop beside it, on the plant's CPU when the plant is pinned: its watchdog's trip (20 ms
    # without a command) counts against the graph only if the bare loop saw no stall of 10 ms or more
    proc = bare_beside(seconds + 8.0, 0 if tuned else -1)        # + the start-up of the two nodes
    log = _two_processes(seconds, "realtime", tuned=tuned)
    bare = bare_result(proc, seconds + 8.0)
    m = re.search(r"run ended at sample (\d+).*missed (\d+), overruns (\d+)", log)
    out = {"settings": ("plant CPU 0 / controller CPU 1, SCHED_FIFO 80, cpu_dma_latency 0 us" if tuned
                        else "normal scheduling, no pinning"), "warning": warning,
           "latched": "input held at 0" in log, "bare": bare}
    if not m:
        return {**out, "samples": None, "late_pct": math.nan, "overruns": None}
    n, missed, over = map(int, m.groups())
    rt = re.search(r"round trip sample->command p50 (\d+) / p99 (\d+) us", log)
    return {**out, "samples": n, "late_commands": missed, "late_pct": 100.0 * missed / max(n, 1), "overruns": over,
            "round_trip_p50_us": float(rt.group(1)) if rt else math.nan,
            "round_trip_p99_us": float(rt.group(2)) if rt else math.nan}


# the ESO-based controllers of Ch. 3-5 (ESOBC, 2-ESOBC, DESO-BC, SESO-BC, ESO-BC), full length
OFFLINE_BATCH = ("ch3_esobc", "ch3_2esobc", "ch4_slow_deso_bc", "ch4_slow_seso_bc", "ch4_fast_deso_bc",
                 "ch4_fast_seso_bc", "ch5_slow_esobc", "ch5_fast_esobc")
# the ESO-based output-feedback controllers of Ch. 7 on the EHA (DESO/SESO-OFRC): reported beside
# it, not checked - the plant's 8 RK4 sub-steps per sample dominate (docs/realtime.md)
OFFLINE_BATCH_EHA = ("ch7_case1_deso_ofrc", "ch7_case1_seso_ofrc", "ch7_case2_deso_ofrc", "ch7_case2_seso_ofrc")


def offline_rates(names=OFFLINE_BATCH) -> dict:
    """The offline batch of ``names``, back to back in one process: on CPython here and on PyPy
    (ehs_runtime.batch; same source), whose digests must equal CPython's."""
    from ehs_runtime.batch import run_batch

    from . import pypy
    paths = [f"scenarios/{n}.yaml" for n in names]
    out = {"cpython": run_batch(paths), "pypy": None, "pypy_error": "", "bit_identical": None}
    try:
        out["pypy"] = pypy.run_batch(paths)           # RuntimeError(pypy.MISSING) without PyPy
        out["bit_identical"] = ([r["digest"] for r in out["pypy"]["runs"]] ==
                                [r["digest"] for r in out["cpython"]["runs"]])
    except (RuntimeError, OSError, ValueError) as e:
        out["pypy_error"] = str(e)
    return out


def _f(v, fmt="{:.1f}") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def report(res: dict) -> str:
    """The figures of one ``./ehs bench --json`` result as a markdown table (docs/performance.md)."""
    loop, bare, rd, br = res["composed_loop"], res["bare_loop"], res.get("composed_loop_with_reader"), \
        res.get("bridge_loop")
    ck = {k.split(" ")[0]: v for k, v in res["checks"].items()}

    def met(key):
        c = ck.get(key)
        return "" if c is None else ("meets" if c["meets_target"] else "**misses**")
    t = res["targets"]
    steps = res["step_costs"]
    other = [r for r in steps if r["controller"] != "nn_smc"]
    nn = [r for r in steps if r["controller"] == "nn_smc"]
    worst = max(other, key=lambda r: r["median_us"])
    lock, sep, off, off7 = res["lockstep"], res["separate_processes_realtime"], res["offline"], res["offline_eha_ch7"]
    best = off["pypy"] or off["cpython"]
    st = res.get("settings") or {}
    rows = [
        ("settings of the composed loops (SCHED_FIFO priority; CPU; cpu_dma_latency)",
         f"{st.get('rt_priority', 0) or 'normal'}; {st.get('cpu', -1) if st.get('cpu', -1) >= 0 else 'any'}; "
         f"{str(st['cpu_dma_latency_us']) + ' us' if st.get('cpu_dma_latency_us', -1) >= 0 else 'system default'}",
         "", ""),
        ("composed loop (sim plant), sensor -> command p50 / p99 / max [us]",
         f"{_f(loop['latency_p50_us'], '{:.0f}')} / {_f(loop['latency_p99_us'], '{:.0f}')} / "
         f"{_f(loop['latency_max_us'], '{:,.0f}')}",
         f"<= {t['loop_latency_p50_us']:.0f} / {t['loop_latency_p99_us']:.0f}",
         " / ".join(x for x in (met("loop_latency_p50_us"), met("loop_latency_p99_us")) if x)),
        ("composed loop, wake-up jitter p50 / p99 / max [us]",
         f"{_f(loop['jitter_p50_us'], '{:.0f}')} / {_f(loop['jitter_p99_us'], '{:.0f}')} / "
         f"{_f(loop['jitter_max_us'], '{:,.0f}')}", "", ""),
        ("composed loop, missed deadlines (max in a row)",
         f"{loop['missed_pct']:.2f} % ({loop['max_consecutive_missed']})",
         f"<= {t['loop_missed_pct']:g} % and <= 2x the bare loop", met("loop_missed_pct")),
        ("bare sleeping loop beside it, same seconds: missed (max in a row), jitter max [us]",
         f"{bare['missed_pct']:.2f} % ({bare['max_consecutive_missed']}), {_f(bare['jitter_max_us'], '{:,.0f}')}",
         "the machine's noise", ""),
        ("composed loop: consecutive-miss trip",
         f"tripped at {loop['max_consecutive_missed']} in a row" if loop.get("latched") else "none",
         "none but in a stall the bare loop saw", met("loop_no_own_trip")),
        ("composed loop, CPU of one core", f"{loop['cpu_pct']:.1f} %", f"<= {t['loop_cpu_pct']:g} %",
         met("loop_cpu_pct")),
    ]
    if rd is not None:
        got = rd.get("telemetry_received") or {}
        rows.append(("the same loop with a reader of its 4 telemetry topics: CPU; missed; messages received",
                     f"{rd['cpu_pct']:.1f} %; {rd['missed_pct']:.2f} %; {min(got.values()) if got else '-'}-"
                     f"{max(got.values()) if got else '-'} of {rd['ticks'] - rd['telemetry_skipped']} per topic",
                     "shown", ""))
    for what, r in (("bridge + emulator thread in one process", br),
                    ("bridge loop, the emulated board its own process (loopcan)", res.get("bridge_loop_board_process"))):
        if r is not None:
            rows.append((f"{what}: sample -> command p50 / p99 [us]; missed; CPU loop thread / process",
                         f"{_f(r['latency_p50_us'], '{:.0f}')} / {_f(r['latency_p99_us'], '{:.0f}')}; "
                         f"{r['missed_pct']:.2f} %; {r['loop_thread_cpu_pct']:.0f} / {r['cpu_pct']:.0f} %", "shown",
                         ""))
    for name, r in (res.get("recorded") or {}).items():
        what = {"composed": "composed loop recorded (MCAP through the telemetry ring)",
                "bridge": "bridge + emulator loop recorded (the emulator a thread of the loop's process)",
                "bridge_board_process": "bridge loop recorded, the emulated board its own process on loopcan "
                                        "(as a real board)",
                "composed_ros2_bag_record": "composed loop recorded by the stock `ros2 bag record -a`"}.get(name, name)
        if "skipped" in r:
            rows.append((what, f"skipped: {r['skipped']}", "", ""))
            continue
        b = r.get("bag", {})
        ok = [res["checks"].get(f"recorded {name}: {k}", {}).get("meets_target") for k in (
            "every sample in the bag", "missed_pct (<= 1 %, <= 2x bare)", "loop_thread_cpu_pct (<= 20 %)",
            "process cpu_pct (<= 40 %)", "no trip but in a stall the bare loop saw")]
        rows.append((f"{what}, {r['seconds']:.0f} s: samples in the bag; missed (bare beside); CPU loop thread / "
                     f"process / tap; most missed in a row (bare)",
                     f"{b.get('samples', '-')} of {b.get('expected', '-')}"
                     + (f" (missing {b['missing']})" if b.get("missing") else "")
                     + f"; {r['missed_pct']:.2f} % ({r['bare']['missed_pct']:.2f} %); "
                     f"{r['loop_thread_cpu_pct']:.0f} / {r['cpu_pct']:.0f} / {_f(r.get('tap_cpu_pct'), '{:.0f}')} %; "
                     f"{r['max_consecutive_missed']} ({r['bare']['max_consecutive_missed']})"
                     + (" - tripped" if r.get("latched") else ""),
                     "all; <= 1 % and <= 2x bare; <= 20 / 40 %; no trip but in a stall the bare loop saw",
                     " / ".join("meets" if v else "**misses**" for v in ok if v is not None)))
    rows += [
        (f"observer + controller step, worst non-NN pair ({worst['controller']} + {worst['observer']}), median",
         f"{worst['median_us']:.1f} us", f"<= {t['step_us']:g} us", met("step_us")),
        ("NN-DOB SMC step, median (mean, p99)",
         ", ".join(f"{r['median_us']:.0f} us ({r['mean_us']:.0f}, {r['p99_us']:.0f})" for r in nn) or "-",
         f"<= {t['nn_step_us']:g} us", met("nn_step_us")),
        ("lockstep over topics, 2 processes (ch5_slow_pid): unpinned / both on one CPU at SCHED_BATCH, median",
         f"{lock['unpinned_median']:,.0f} / {lock['colocated_median']:,.0f} steps/s",
         f">= {t['lockstep_steps_per_s']:,.0f} steps/s (best placement)", met("lockstep_steps_per_s")),
        ("real time, 2 processes, normal scheduling: round trip p50 / p99; commands later than the next tick",
         f"{_f(sep.get('round_trip_p50_us'), '{:.0f}')} / {_f(sep.get('round_trip_p99_us'), '{:.0f}')} us; "
         f"{_f(sep.get('late_pct'), '{:.1f}')} %", "shown", ""),
    ]
    tuned = res.get("separate_processes_realtime_tuned")
    if tuned is not None:
        rows.append(("real time, 2 processes as a bench PC runs them (one CPU each, SCHED_FIFO 80, "
                     "cpu_dma_latency 0): round trip p50 / p99; late",
                     f"{_f(tuned.get('round_trip_p50_us'), '{:.0f}')} / {_f(tuned.get('round_trip_p99_us'), '{:.0f}')}"
                     f" us; {_f(tuned.get('late_pct'), '{:.2f}')} %", "p99 <= 500 us; <= 1 %", met("separate")))
    rows += [
        (f"offline batch, 8 ESO scenarios of Ch. 3-5, {best['interpreter']} (CPython)",
         f"{best['steps_per_s']:,.0f} ({off['cpython']['steps_per_s']:,.0f}) steps/s",
         f">= {t['offline_steps_per_s']:,.0f} steps/s", met("offline_steps_per_s")),
        ("offline batch, 4 ESO scenarios of Ch. 7 (EHA, 8 RK4 sub-steps), PyPy (CPython)",
         f"{_f((off7['pypy'] or {}).get('steps_per_s'), '{:,.0f}')} ({off7['cpython']['steps_per_s']:,.0f}) steps/s",
         "shown", ""),
    ]
    out = ["| figure | value | target | |", "|---|---|---|---|"]
    out += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--scenario", default=DEFAULT, help="scenario of the composed loop (default: %(default)s)")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the loop (0 = normal)")
    ap.add_argument("--cpu", type=int, default=-1, help="pin the loop to this CPU")
    ap.add_argument("--lockstep-cpu", type=int, default=None,
                    help="CPU of the co-located lockstep run (default: the last CPU this process may use)")
    ap.add_argument("--lockstep-runs", type=int, default=3, help="lockstep runs per placement (median)")
    ap.add_argument("--reader-seconds", type=float, default=20.0,
                    help="length of the composed loop run with a telemetry reader attached (0 = skip it)")
    ap.add_argument("--bridge-seconds", type=float, default=20.0,
                    help="length of the bridge + emulator loop run (0 = skip it)")
    ap.add_argument("--bridge-scenario", default=BRIDGE, help="scenario of that run (default: %(default)s)")
    ap.add_argument("--recorded-seconds", type=float, default=60.0,
                    help="length of the recorded runs: the composed loop and the bridge loop with every sample "
                         "recorded to MCAP through the telemetry ring, and with the stock ros2 bag record -a "
                         "where it is installed (0 = skip them)")
    ap.add_argument("--soak", type=float, default=0.0, metavar="SECONDS",
                    help="only an endurance run: the composed loop recorded for SECONDS, resident memory at the "
                         "start, after the first minute and at the end")
    ap.add_argument("--soak-observers", default=",".join(SOAK_OBSERVERS), metavar="TYPE,...",
                    help="the soak's shadow observer nodes (observer types; '' = none; default: %(default)s)")
    ap.add_argument("--cpu-dma-latency", type=int, default=-1, metavar="US",
                    help="the composed loops hold this PM QoS request while they run (ehs_rt.cpu_dma_latency_us; "
                         "0 = CPUs never halt, as a bench PC is set up: docs/realtime.md; -1 = leave it)")
    ap.add_argument("--cli-calls", type=int, default=0, metavar="N",
                    help="only this: the composed loop (sim and bridge) while N rounds of CLI-like service calls "
                         "(param get/set/list/describe, lifecycle get) come from fresh participants, with the "
                         "services relayed and, for comparison, left to the executor (issue 36)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--report", metavar="RESULT.json", default=None,
                    help="print the markdown table of a saved --json result and exit (docs/performance.md)")
    a = ap.parse_args(argv)
    if a.report:
        import json
        print(report(json.loads(Path(a.report).read_text())), end="")
        return 0
    os.environ["EHS_BENCH_CPU_DMA_LATENCY_US"] = str(a.cpu_dma_latency)    # read by every composed run
    settings = {"rt_priority": a.rt_priority, "cpu": a.cpu, "cpu_dma_latency_us": a.cpu_dma_latency}
    ls_cpu = a.lockstep_cpu if a.lockstep_cpu is not None else max(os.sched_getaffinity(0))
    scenario = str(find_config(a.scenario))
    if a.soak > 0:
        if a.soak <= 60.0:
            ap.error(f"--soak {a.soak:g}: more than 60 s (memory grows while the run starts; the soak compares "
                     f"it after the first minute)")
        from ehs_core.registry import OBSERVERS
        types = tuple(t.strip() for t in a.soak_observers.split(",") if t.strip())
        unknown = [t for t in types if t not in OBSERVERS]
        if unknown:
            ap.error(f"--soak-observers: no observer type {', '.join(unknown)} (have: {', '.join(OBSERVERS.names())})")
        return soak(scenario, a.soak, a.rt_priority, a.cpu, a.json, types)
    if a.cli_calls > 0:
        from .experiment import isolate_graph
        isolate_graph(lambda s: print(s, file=sys.stderr))
        runs = []
        for source, scn in (("sim", scenario), ("bridge", str(find_config(a.bridge_scenario)))):
            for relay in (True, False):
                runs.append(cli_calls(scn, a.seconds, a.cli_calls, a.rt_priority, a.cpu, relay, source))
                print(cli_line(runs[-1]), file=sys.stderr, flush=True)
        if a.json:
            print(jsonio.dumps({"settings": settings, "cli_calls": runs}, indent=2, default=str))
        return 0
    print(f"ehs bench: composed loop {a.seconds:g} s ({Path(scenario).stem}) with a bare loop beside it, "
          f"bridge + emulator loop {a.bridge_seconds:g} s, step costs, lockstep, offline ...", file=sys.stderr)
    from .experiment import isolate_graph
    isolate_graph(lambda s: print(s, file=sys.stderr))
    bare_proc = bare_beside(a.seconds, a.cpu)
    loop = composed(scenario, a.seconds, a.rt_priority, a.cpu)
    bare = bare_result(bare_proc, a.seconds)
    with_reader = None
    if a.reader_seconds > 0:
        with_reader = composed(scenario, a.reader_seconds, a.rt_priority, a.cpu, reader=True)
    bridge = bridge_bp = None
    if a.bridge_seconds > 0:
        bridge = composed(str(find_config(a.bridge_scenario)), a.bridge_seconds, a.rt_priority, a.cpu, "bridge")
        bridge_bp = composed(str(find_config(a.bridge_scenario)), a.bridge_seconds, a.rt_priority, a.cpu, "bridge",
                             board_process=True)
    rec = None
    if a.recorded_seconds > 0:
        rec = {"composed": recorded(scenario, a.recorded_seconds, a.rt_priority, a.cpu),
               "bridge": recorded(str(find_config(a.bridge_scenario)), a.recorded_seconds, a.rt_priority, a.cpu,
                                  "bridge"),
               "bridge_board_process": recorded(str(find_config(a.bridge_scenario)), a.recorded_seconds,
                                                a.rt_priority, a.cpu, "bridge", board_process=True),
               "composed_ros2_bag_record": recorded(scenario, a.recorded_seconds, a.rt_priority, a.cpu, stock=True)}
    steps = step_costs()
    lock_free = [lockstep_rate() for _ in range(a.lockstep_runs)]
    lock_pinned = [lockstep_rate(cpu=ls_cpu) for _ in range(a.lockstep_runs)]
    lock = {"unpinned_runs": lock_free, "colocated_runs": lock_pinned, "colocated_cpu": ls_cpu,
            "unpinned_median": percentile(lock_free, 50), "colocated_median": percentile(lock_pinned, 50)}
    best_ls = max(lock["unpinned_median"], lock["colocated_median"])
    sep = separate_processes_realtime()
    sep_tuned = separate_processes_realtime(tuned=True)
    off = offline_rates()
    off_eha = offline_rates(OFFLINE_BATCH_EHA)
    best_off = off["pypy"] or off["cpython"]
    nn = [r for r in steps if r["controller"] == "nn_smc"]
    other = [r for r in steps if r["controller"] != "nn_smc"]
    checks = {
        "loop_latency_p50_us": (loop["latency_p50_us"], loop["latency_p50_us"] <= TARGETS["loop_latency_p50_us"]),
        "loop_latency_p99_us": (loop["latency_p99_us"], loop["latency_p99_us"] <= TARGETS["loop_latency_p99_us"]),
        "loop_missed_pct": (loop["missed_pct"], loop["missed_pct"] <= TARGETS["loop_missed_pct"]
                            and loop["missed_pct"] <= 2.0 * max(bare["missed_pct"], 0.05)),
        "loop_cpu_pct": (loop["cpu_pct"], loop["cpu_pct"] <= TARGETS["loop_cpu_pct"]),
        "loop_no_own_trip (no trip but in a stall the bare loop saw)": (float(loop["max_consecutive_missed"]),
                                                                        no_own_trip(loop, bare)),
        "step_us (worst non-NN pair, median)": (max(r["median_us"] for r in other),
                                                max(r["median_us"] for r in other) <= TARGETS["step_us"]),
        "nn_step_us (median)": (max((r["median_us"] for r in nn), default=math.nan),
                                all(r["median_us"] <= TARGETS["nn_step_us"] for r in nn)),
        "lockstep_steps_per_s (median, best placement)": (best_ls, best_ls >= TARGETS["lockstep_steps_per_s"]),
        f"offline_steps_per_s (ESO batch, {best_off['interpreter'].split()[0]})": (
            best_off["steps_per_s"], best_off["steps_per_s"] >= TARGETS["offline_steps_per_s"]
            and off["bit_identical"] is not False),
    }
    checks["separate processes, tuned: round trip p99 <= 500 us, <= 1 % late, no trip but in a bare-loop stall"] = (
        sep_tuned.get("round_trip_p99_us", math.nan),
        sep_tuned.get("round_trip_p99_us", math.inf) <= 500.0 and sep_tuned.get("late_pct", math.inf) <= 1.0
        and no_own_trip(sep_tuned, sep_tuned.get("bare", {})))
    if rec is not None:
        for name, r in rec.items():
            if "skipped" in r:
                continue
            checks[f"recorded {name}: every sample in the bag"] = (r["bag"].get("samples", 0),
                                                                   bool(r["bag"].get("complete")))
            checks[f"recorded {name}: missed_pct (<= 1 %, <= 2x bare)"] = (
                r["missed_pct"], r["missed_pct"] <= 1.0 and r["missed_pct"] <= 2.0 * max(r["bare"]["missed_pct"], 0.05))
            checks[f"recorded {name}: loop_thread_cpu_pct (<= 20 %)"] = (r["loop_thread_cpu_pct"],
                                                                         r["loop_thread_cpu_pct"] <= 20.0)
            checks[f"recorded {name}: process cpu_pct (<= 40 %)"] = (r["cpu_pct"], r["cpu_pct"] <= 40.0)
            checks[f"recorded {name}: no trip but in a stall the bare loop saw"] = (
                float(r["max_consecutive_missed"]), no_own_trip(r, r["bare"]))
    res = {"settings": settings, "composed_loop": loop, "bare_loop": bare, "composed_loop_with_reader": with_reader, "bridge_loop": bridge,
           "bridge_loop_board_process": bridge_bp,
           "recorded": rec,
           "step_costs": steps, "lockstep": lock, "separate_processes_realtime": sep,
           "separate_processes_realtime_tuned": sep_tuned,
           "offline": off, "offline_eha_ch7": off_eha, "targets": TARGETS,
           "checks": {k: {"value": v, "meets_target": ok} for k, (v, ok) in checks.items()}}
    if a.json:
        print(jsonio.dumps(res, indent=2, default=str))
        return 0
    print(f"\ncomposed loop ({loop['seconds']:.0f} s, {loop['rate_hz']:.1f} Hz): sensor->command p50 "
          f"{loop['latency_p50_us']:.0f} / p99 {loop['latency_p99_us']:.0f} / max {loop['latency_max_us']:.0f} us; "
          f"wake-up jitter p50 {loop['jitter_p50_us']:.0f} / p99 {loop['jitter_p99_us']:.0f} / max "
          f"{loop['jitter_max_us']:.0f} us; missed {loop['missed']} ({loop['missed_pct']:.2f} %), max in a row "
          f"{loop['max_consecutive_missed']}; CPU {loop['cpu_pct']:.1f} %; telemetry skipped {loop['telemetry_skipped']}"
          f"\n  stages p50/p99 [us]: " + ", ".join(f"{st} {loop.get(st + '_p50_us', math.nan):.0f}/"
                                                 f"{loop.get(st + '_p99_us', math.nan):.0f}"
                                                 for st in ("read", "estimate_control", "write", "telemetry"))
          + (f"\n  warning: {loop['rt_warning']}" if loop.get("rt_warning") else ""))
    print(f"bare loop (its own process, {bare['seconds']:.0f} s beside the loop): jitter p50 "
          f"{bare['jitter_p50_us']:.0f} / p99 {bare['jitter_p99_us']:.0f} / max {bare['jitter_max_us']:.0f} us; "
          f"missed {bare['missed']} ({bare['missed_pct']:.2f} %), max in a row {bare['max_consecutive_missed']}; "
          f"CPU {bare['cpu_pct']:.1f} %")
    if with_reader is not None:
        w = with_reader
        print(f"the same loop with a telemetry reader in another process ({w['seconds']:.0f} s; received "
              f"{', '.join(f'{k.split(chr(47))[-1]} {v}' for k, v in (w.get('telemetry_received') or {}).items())}): "
              f"sensor->command p50 {w['latency_p50_us']:.0f} / p99 {w['latency_p99_us']:.0f} us; missed "
              f"{w['missed']} ({w['missed_pct']:.2f} %); CPU {w['cpu_pct']:.1f} %; telemetry p50 "
              f"{w.get('telemetry_p50_us', math.nan):.0f} / p99 {w.get('telemetry_p99_us', math.nan):.0f} us, "
              f"skipped {w['telemetry_skipped']}")
    for bridge, where in ((bridge, "the emulator a thread of the loop's process"),
                          (bridge_bp, "the emulated board its own process on loopcan")):
        if bridge is None:
            continue
        b = bridge.get("bridge", {})
        print(f"bridge loop ({where}; {bridge['seconds']:.0f} s, {Path(a.bridge_scenario).stem}; the board's "
              f"samples clock it): sample->command p50 {bridge['latency_p50_us']:.0f} / p99 "
              f"{bridge['latency_p99_us']:.0f} us (p50 read {bridge.get('read_p50_us', math.nan):.0f}, estimate+control "
              f"{bridge.get('estimate_control_p50_us', math.nan):.0f}, write {bridge.get('write_p50_us', math.nan):.0f});"
              f" arrival jitter "
              f"p50 {bridge['jitter_p50_us']:.0f} / p99 {bridge['jitter_p99_us']:.0f} us; missed {bridge['missed']} "
              f"({bridge['missed_pct']:.2f} %); CPU: loop thread {bridge['loop_thread_cpu_pct']:.1f} %, process "
              f"{bridge['cpu_pct']:.1f} %; bridge {b.get('state')}"
              + (f" ({b.get('fault')})" if b.get("fault") else "")
              + (f", loop latched: {bridge['latched']}" if bridge.get("latched") else "") + ", "
              f"{b.get('frames_in')} frames in, bad {sum(v for k, v in b.items() if k.startswith('bad_'))}"
              + (f"; {bridge['error']}" if bridge.get("error") else ""))
    if rec is not None:
        print("\nrecorded runs (every sample to MCAP through the telemetry ring; the bare loop beside each):")
        for name, r in rec.items():
            print("  " + recorded_line(name, r))
    print("\nper-step cost of observer + controller (ControlStack.step):")
    for r in steps:
        print(f"  {r['controller']:12s} {r['observer']:8s} {r['model']:6s} {r['median_us']:8.1f} us median "
              f"{r['mean_us']:8.1f} us mean {r['p99_us']:8.1f} us p99   ({r['scenario']})")
    print(f"\nlockstep over topics, 2 processes (ch5_slow_pid, 5 s), median of {a.lockstep_runs}: "
          f"{lock['unpinned_median']:.0f} steps/s unpinned {[int(v) for v in lock_free]}, "
          f"{lock['colocated_median']:.0f} steps/s both on CPU {ls_cpu} {[int(v) for v in lock_pinned]}")
    for r in (sep, sep_tuned):
        print(f"real time, 2 processes (plant_node + controller_node, 5 s; {r['settings']}): sample -> command "
              f"round trip p50 {r.get('round_trip_p50_us', math.nan):.0f} / p99 "
              f"{r.get('round_trip_p99_us', math.nan):.0f} us; {r['late_pct']:.2f} % of commands later than the "
              f"next tick, {r['overruns']} overruns" + ("; the plant's watchdog tripped" if r.get("latched") else "")
              + (f"; bare loop beside: missed {r['bare']['missed_pct']:.2f} %, max in a row "
                 f"{r['bare']['max_consecutive_missed']}" if r.get("bare") else "")
              + (f"\n  warning: {r['warning']}" if r.get("warning") else ""))
    print(f"\noffline batch: the {len(OFFLINE_BATCH)} ESO-based scenarios of Ch. 3-5 back to back in one process")
    for key in ("cpython", "pypy"):
        b = off[key]
        if b is None:
            print(f"  PyPy: {off['pypy_error']}")
            continue
        print(f"  {b['interpreter']:14s} {b['samples']} samples in {b['seconds']:.2f} s: {b['steps_per_s']:.0f} steps/s "
              f"(first run {b['first_steps_per_s']:.0f}; runs {min(r['steps_per_s'] for r in b['runs']):.0f}-"
              f"{max(r['steps_per_s'] for r in b['runs']):.0f})")
    if off["pypy"] is not None:
        print(f"  PyPy's command and error columns bit-identical to CPython's: {off['bit_identical']}")
    print(f"offline batch, Ch. 7 on the EHA ({len(OFFLINE_BATCH_EHA)} DESO/SESO-OFRC scenarios, 8 RK4 sub-steps; "
          f"reported, not checked):")
    for key in ("cpython", "pypy"):
        b = off_eha[key]
        if b is not None:
            print(f"  {b['interpreter']:14s} {b['samples']} samples in {b['seconds']:.2f} s: {b['steps_per_s']:.0f} "
                  f"steps/s")
    if off_eha["pypy"] is not None:
        print(f"  bit-identical: {off_eha['bit_identical']}")
    print("\ntarget checks:")
    for k, (v, ok) in checks.items():
        print(f"  {k:40s} {v:12.1f}   {'meets' if ok else 'MISSES'} the target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
