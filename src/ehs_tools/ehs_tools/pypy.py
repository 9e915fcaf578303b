"""PyPy for the ROS-free tools: the offline batch, reproduce and convergence under PyPy.

``./ehs setup`` makes a PyPy venv with numpy and PyYAML where ``pypy3`` is installed and
exports its interpreter as ``EHS_PYPY``.  The ROS-free packages run there from the same files
CPython runs: every installed distribution that declares ehs plug-ins (entry points in the
``ehs.*`` groups) or is one of the ROS-free packages below is put on PyPy's path by its
location in this environment, egg-info included, so PyPy's registry finds the same plug-ins
(a lab's own included).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

ROS_FREE = ("ehs_core", "ehs_runtime", "ehs_observers", "ehs_controllers", "ehs_tools")
MISSING = "no PyPy environment (EHS_PYPY): sudo apt install pypy3 pypy3-venv, then ./ehs setup"


def interpreter() -> str | None:
    """The PyPy venv's python, or None when there is none (EHS_PYPY unset, 'none' or missing)."""
    p = os.environ.get("EHS_PYPY", "")
    return p if p and p != "none" and Path(p).exists() else None


def _dist_paths() -> list[str]:
    """The sys.path entries holding the ROS-free packages and every ehs plug-in distribution."""
    paths = []
    for d in metadata.distributions():
        name = (d.metadata["Name"] or "").replace("-", "_")
        groups = {ep.group for ep in d.entry_points}
        if name in ROS_FREE or any(g.startswith("ehs.") for g in groups):
            p = str(d.locate_file(""))
            if p not in paths:
                paths.append(p)
    return paths


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(_dist_paths())
    return env


def run_module(module: str, argv: list, prog: str, timeout: float | None = None) -> int:
    """``pypy -m MODULE ARGV`` (``--pypy`` dropped from ARGV) with its output on ours: the batch
    and the ROS-free tools (reproduce, convergence).  Without PyPy: ``PROG --pypy: MISSING`` and
    exit code 2."""
    py = interpreter()
    if py is None:
        print(f"{prog} --pypy: {MISSING}", file=sys.stderr)
        return 2
    argv = [x for x in argv if x != "--pypy"]
    return subprocess.run([py, "-m", module, *argv], env=_env(), timeout=timeout).returncode


def run_batch(args: list, timeout: float = 3600.0) -> dict:
    """``python -m ehs_runtime.batch --json ARGS`` under PyPy; its JSON result."""
    py = interpreter()
    if py is None:
        raise RuntimeError(MISSING)
    r = subprocess.run([py, "-m", "ehs_runtime.batch", "--json", *args], env=_env(), capture_output=True,
                       text=True, timeout=timeout)
    if r.returncode != 0:
        raise RuntimeError(f"PyPy batch failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    return json.loads(r.stdout)
