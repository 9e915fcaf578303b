"""Shared fixtures.  Tests run inside the built environment (./ehs test)."""
from __future__ import annotations

import copy
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"

# rt_loop with its missed-tick latch off (both rules: a run of misses, and their rate), for a test about
# something else that a stall of this VM must not end (the latch has tests of its own)
LATCH_OFF = ["-p", "ehs_rt:thresholds.max_consecutive_misses:=100000", "-p", "ehs_rt:thresholds.miss_rate_trip_pct:=0.0"]

# One DDS domain per test session, so that tests never talk to another graph on this machine.
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(30, 200)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def load_doc(name: str) -> dict:
    from ehs_core.yamlio import safe_load
    with open(SCENARIOS / name) as f:
        return safe_load(f)


def write_doc(doc: dict, path: Path) -> Path:
    import yaml
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def short_scenario(tmp_path: Path, duration: float = 1.0, name: str = "ch5_slow_pid.yaml", edit=None,
                   tag: str = "") -> Path:
    """A copy of a thesis scenario shortened to ``duration`` seconds (window = second half)."""
    doc = copy.deepcopy(load_doc(name))
    run = doc["/**"]["ros__parameters"]["run"]
    run.update(duration=duration, window_t0=duration / 2, window_t1=duration)
    if edit:
        edit(doc)
    return write_doc(doc, tmp_path / f"short{tag}_{name}")


def executable(pkg: str, exe: str) -> str:
    from ehs_tools.procs import executable as ex
    return ex(pkg, exe)


def start_node(pkg: str, exe: str, params: Path, *extra: str, log: Path | None = None) -> subprocess.Popen:
    cmd = [executable(pkg, exe), "--ros-args", "--params-file", str(params), *extra]
    if log:
        from ehs_tools.procs import popen_logged
        return popen_logged(cmd, log, text=True)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="session")
def ros():
    """rclpy initialised once for the session, with an EventsExecutor spinning in a thread."""
    import threading

    import rclpy
    from rclpy.experimental import EventsExecutor
    rclpy.init(args=[])
    ex = EventsExecutor()
    stop = threading.Event()
    # a node is added, removed and destroyed only between two spins, never while the executor's thread is
    # inside spin_once (a 26-min hang of the one-loop-core test at 90 % CPU followed ros.drop on a spinning
    # EventsExecutor once; rclpy does not promise that removal is safe mid-spin).  ``waiting`` keeps the
    # spinner out of the lock while a test thread wants it (a released Lock is not handed over fairly)
    lock = threading.Lock()
    waiting = threading.Event()

    def spin():
        while not stop.is_set():
            if waiting.is_set():
                time.sleep(0.001)
                continue
            with lock:
                ex.spin_once(timeout_sec=0.02)

    th = threading.Thread(target=spin, daemon=True)
    th.start()

    import contextlib

    @contextlib.contextmanager
    def between_spins():
        waiting.set()
        try:
            with lock:
                yield
        finally:
            waiting.clear()

    class Ros:
        executor = ex

        @staticmethod
        def node(name):
            n = rclpy.create_node(name)
            with between_spins():
                ex.add_node(n)
            return n

        @staticmethod
        def drop(n):
            with between_spins():
                ex.remove_node(n)
                n.destroy_node()

    yield Ros
    stop.set()
    th.join(timeout=2)
    rclpy.shutdown()


# ------------------------------------------------------------------ waiting for events
def wait_for(cond, timeout=20.0, step=0.02):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        time.sleep(step)
    return False


READ_ONLY_SERVICES = ("/describe_parameters", "/get_parameters", "/list_parameters", "/get_parameter_types",
                      "/get_state")


def call_service(node, srv_type, name, request, timeout=30.0):
    """Call a service of a node under test and return its response.  A read-only service (parameters,
    lifecycle state) is asked again every 2 s until it answers: a request sent while the server's
    response writer has not yet matched the client's reader is lost (DDS discovery: seen in a full
    run, 'describe_parameters did not answer' although the service was listed); a service with an
    effect (reset, e-stop) is asked once."""
    cli = node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), f"no service {name}"
    resend = name.endswith(READ_ONLY_SERVICES)
    t0 = time.monotonic()
    while True:
        fut = cli.call_async(request)
        if wait_for(fut.done, timeout=2.0 if resend else timeout):
            return fut.result()
        assert resend and time.monotonic() - t0 < timeout, f"{name} did not answer"


def stop_all(*procs, sig=signal.SIGINT, timeout=20):
    """Signal the processes still running, then wait for each (``timeout`` s), killing one that hangs."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


def start_rt_loop_sim(log: Path, seconds: float) -> subprocess.Popen:
    """rt_loop on the sim plant (ch4_slow_desmo_bc) in real time for ``seconds``, its missed-tick latch off
    (LATCH_OFF: a stall of this VM must not end a test about something else), output to ``log``."""
    from ehs_core.files import find_config
    from ehs_tools.procs import popen_logged
    return popen_logged([executable("ehs_bringup", "rt_loop"), "--ros-args", "--params-file",
                         str(find_config("scenarios/ch4_slow_desmo_bc.yaml")), "-p", "run.mode:=realtime",
                         "-p", f"ehs_rt:seconds:={seconds}", *LATCH_OFF], log)


def write_sample_bag(path: Path, storage: str, n: int):
    """A bag of ``n`` ControllerState samples 0 .. n-1 (1 ms apart) by the project's writer, a checkpoint
    every 100; returns the writer, still open (the caller closes it, or leaves it as a killed one)."""
    from rclpy.serialization import serialize_message

    from ehs_msgs.msg import ControllerState
    from ehs_record import bagio
    from ehs_record.bagwriter import BagWriter
    w = BagWriter(path, storage)
    w.open()
    conn = w.add_connection("/ehs/controller_state", "ehs_msgs/msg/ControllerState", bagio.typestore())
    msg = ControllerState()
    for k in range(n):
        msg.sample = k
        w.write(conn, 1_000_000_000 + k * 1_000_000, serialize_message(msg))
        if k % 100 == 99:
            w.checkpoint()
    return w


def run_to_exit(p, timeout=60):
    try:
        out, _ = p.communicate(timeout=timeout)
    except Exception:
        p.kill()
        out, _ = p.communicate()
    return p.returncode, out or ""


# -------------------------------------------------------- an exact linear plant for observers
DT = 1e-3


class LinearModel:
    """x2' = x3 - a x2 + d1,  x3' = -b x3 + u + d2; x3 measured as p1 - p2."""
    a, b = 5.0, 50.0

    def f_mech(self, x1, x2):
        return -self.a * x2

    def f_mech_stiff(self, x1, x2):          # no stiff friction (PlantModel's default)
        return 0.0

    def solve_mech_implicit(self, x1, b, h):
        return b

    def df_mech(self, x1, x2):
        return -self.a

    def f_press(self, x1, x2, x3):
        return -self.b * x3

    def g_in(self, x1, x3, u):
        return 1.0

    def x3_from_pressures(self, p1, p2):
        return p1 - p2


def run_linear(obs, d1, d2, T=3.0, u=lambda t: 20.0 * math.sin(3 * t)):
    """Simulate the linear plant exactly (fine RK4) and feed the observer sampled measurements."""
    from ehs_core.integrators import rk4
    from ehs_core.signals import Measurement
    mod = LinearModel()
    x = (0.0, 0.0, 0.0)
    est = None
    u_prev = 0.0
    for k in range(int(T / DT) + 1):
        t = k * DT
        est = obs.step(Measurement(k=k, t=t, angle=x[0], p1=x[2], p2=0.0), u_prev, DT)
        uk = u(t)
        f = lambda tt, s: (s[1], s[2] + mod.f_mech(0, s[1]) + d1, mod.f_press(0, 0, s[2]) + uk + d2)
        x = rk4(f, t, x, DT, 10)
        u_prev = uk
    return est, x


def python() -> str:
    return sys.executable


@pytest.fixture
def in_process():
    """Build real node classes in this process on a private rclpy context with their parameters from a
    file: ``make(NodeClass, params_file, *ros_args, **kwargs)``.  Everything is destroyed afterwards."""
    import rclpy
    made = []

    def make(cls, params_file, *ros_args, **kwargs):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(params_file), *ros_args])
        node = cls(context=ctx, **kwargs)
        made.append((node, ctx))
        return node
    yield make
    for node, ctx in made:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        ctx.destroy()
    # and their DDS participants with them, now: the nodes sit in reference cycles, so the participants
    # lived on until the garbage collector ran, and a later test's service client could pick one of
    # these (unspun) nodes' servers of the same name - a bridge process's /ehs_bridge/get_state "did not
    # answer" when the in-process nodes of test_bridge_faults ran before it
    made.clear()
    import gc
    gc.collect()


def scenario_copy(tmp_path: Path, name: str, edit=None, duration: float = 1.0) -> Path:
    """``short_scenario`` with a callable that edits the document (sections by node name)."""
    return short_scenario(tmp_path, duration=duration, name=name, edit=edit, tag=str(len(list(tmp_path.iterdir()))))
