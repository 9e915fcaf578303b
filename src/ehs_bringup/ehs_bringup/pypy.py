"""The offline batch (ehs_core.batch) under PyPy, and ``./ehs batch``.

    ./ehs batch [--pypy] [--json] [--duration S] [--repeat N] SCENARIO.yaml ...

``./ehs setup`` makes a PyPy venv with numpy and PyYAML where ``pypy3`` is installed and
exports its interpreter as ``EHS_PYPY``.  The ROS-free packages (ehs_core, ehs_observers,
ehs_controllers) are put on its path from the source tree: the same files CPython runs.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

PACKAGES = ("ehs_core", "ehs_observers", "ehs_controllers")
MISSING = "no PyPy environment (EHS_PYPY): sudo apt install pypy3 pypy3-venv, then ./ehs setup"


def interpreter() -> str | None:
    """The PyPy venv's python, or None when there is none (EHS_PYPY unset, 'none' or missing)."""
    p = os.environ.get("EHS_PYPY", "")
    return p if p and p != "none" and Path(p).exists() else None


def _env(extra: tuple = ()) -> dict:
    root = Path(os.environ.get("EHS_ROOT", Path(__file__).resolve().parents[3]))
    env = dict(os.environ, EHS_ROOT=str(root))
    env["PYTHONPATH"] = os.pathsep.join(str(root / "src" / p) for p in PACKAGES + tuple(extra))
    return env


def run_module(module: str, argv: list, prog: str, timeout: float | None = None) -> int:
    """``pypy -m MODULE ARGV`` (``--pypy`` dropped from ARGV) with its output on ours: the batch
    and the ROS-free tools of ehs_bringup (reproduce, convergence: they import only ehs_core,
    ehs_observers, ehs_controllers).  Without PyPy: ``PROG --pypy: MISSING`` and exit code 2."""
    py = interpreter()
    if py is None:
        print(f"{prog} --pypy: {MISSING}", file=sys.stderr)
        return 2
    argv = [x for x in argv if x != "--pypy"]
    return subprocess.run([py, "-m", module, *argv], env=_env(("ehs_bringup",)), timeout=timeout).returncode


def run_batch(args: list, timeout: float = 3600.0) -> dict:
    """``python -m ehs_core.batch --json ARGS`` under PyPy; its JSON result."""
    py = interpreter()
    if py is None:
        raise RuntimeError(MISSING)
    r = subprocess.run([py, "-m", "ehs_core.batch", "--json", *args], env=_env(), capture_output=True,
                       text=True, timeout=timeout)
    if r.returncode != 0:
        raise RuntimeError(f"PyPy batch failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    return json.loads(r.stdout)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--pypy" not in argv:
        from ehs_core.batch import main as batch_main
        return batch_main(argv)
    return run_module("ehs_core.batch", argv, "ehs batch")


if __name__ == "__main__":
    raise SystemExit(main())
