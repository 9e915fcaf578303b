"""Shared fixtures.  Tests run inside the built environment (./ehs test)."""
from __future__ import annotations

import copy
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"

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
    from ehs_bringup.procs import executable as ex
    return ex(pkg, exe)


def start_node(pkg: str, exe: str, params: Path, *extra: str, log: Path | None = None) -> subprocess.Popen:
    cmd = [executable(pkg, exe), "--ros-args", "--params-file", str(params), *extra]
    out = open(log, "w") if log else subprocess.PIPE
    return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="session")
def ros():
    """rclpy initialised once for the session, with an EventsExecutor spinning in a thread."""
    import threading

    import rclpy
    from rclpy.experimental import EventsExecutor
    rclpy.init(args=[])
    ex = EventsExecutor()
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.02)

    th = threading.Thread(target=spin, daemon=True)
    th.start()

    class Ros:
        executor = ex

        @staticmethod
        def node(name):
            n = rclpy.create_node(name)
            ex.add_node(n)
            return n

        @staticmethod
        def drop(n):
            ex.remove_node(n)
            n.destroy_node()

    yield Ros
    stop.set()
    th.join(timeout=2)
    rclpy.shutdown()


def python() -> str:
    return sys.executable


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: starts real ROS 2 nodes (processes) on a private DDS domain")
    # lark (a rosidl dependency) still imports sre_parse; not ours to fix
    config.addinivalue_line("filterwarnings", "ignore:module 'sre_:DeprecationWarning")
