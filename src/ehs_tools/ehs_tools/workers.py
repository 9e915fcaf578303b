"""Where the runs of a sweep or a tuning study execute: this process, a local pool, PyPy workers, Ray.

Every executor maps a plain function of plain data over a task list and returns the results **in
task order**, so a study's table does not depend on who ran it or in what order the runs finished
(a run itself is a deterministic function of its task: ehs_tools.sweep.run_point).

- ``InProcess``: one after the other, here (``--workers 1``).
- ``LocalPool``: ``N`` spawned CPython processes (concurrent.futures), kept for the executor's life,
  so that a tuning study does not pay the start-up per trial.
- ``PyPyPool``: ``N`` PyPy processes (the venv ``./ehs setup`` makes where pypy3 is installed, as
  ``./ehs batch --pypy``), each reading pickled tasks on its stdin and writing pickled results on its
  stdout (``python -m ehs_tools.workers``).  The ROS-free packages compute the same IEEE doubles
  under PyPy as under CPython (ehs_runtime.batch), so the results are the same, only faster.
- ``RayPool``: the tasks as Ray tasks on a cluster (``ray.init(address)``: ``auto`` = the one
  ``ray start`` made on this machine, or ``HOST:PORT``).  Ray is imported here only, only when asked
  for: nothing else of the project needs it (docs/tuning.md).
"""
from __future__ import annotations

import os
import pickle
import queue
import struct
import subprocess
import sys
import threading


class InProcess:
    name = "this process"
    workers = 1

    def map(self, fn, tasks: list) -> list:
        return [fn(t) for t in tasks]

    def close(self):
        pass


class LocalPool:
    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        self.workers = workers
        self.name = f"a local pool of {workers} CPython processes"
        self._ex = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn, tasks: list) -> list:
        chunk = max(1, len(tasks) // (4 * self.workers))
        return list(self._ex.map(fn, tasks, chunksize=chunk))

    def close(self):
        self._ex.shutdown(wait=True, cancel_futures=True)


# ------------------------------------------------------------------------------------ PyPy workers
def _send(fh, obj) -> None:
    b = pickle.dumps(obj, protocol=4)
    fh.write(struct.pack("<Q", len(b)) + b)
    fh.flush()


def _recv(fh):
    head = fh.read(8)
    if len(head) < 8:
        raise EOFError("the worker's pipe closed")
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(fh.read(n))


class PyPyPool:
    """``workers`` PyPy processes fed task by task (a worker takes the next task when it is done)."""

    def __init__(self, workers: int):
        from .pypy import MISSING, _env, interpreter
        py = interpreter()
        if py is None:
            raise RuntimeError(MISSING)
        self.workers = workers
        self.name = f"a local pool of {workers} PyPy processes"
        self._procs = [subprocess.Popen([py, "-m", "ehs_tools.workers"], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, env=_env()) for _ in range(workers)]

    def map(self, fn, tasks: list) -> list:
        target = (fn.__module__, fn.__qualname__)
        todo: queue.Queue = queue.Queue()
        for i, t in enumerate(tasks):
            todo.put(i)
        out = [None] * len(tasks)
        errors = []

        def feed(p):
            while not errors:
                try:
                    i = todo.get_nowait()
                except queue.Empty:
                    return
                try:
                    _send(p.stdin, (target, tasks[i]))
                    ok, res = _recv(p.stdout)
                except (EOFError, OSError) as e:
                    errors.append(f"a PyPy worker died ({e}; exit code {p.poll()})")
                    return
                if not ok:
                    errors.append(res)
                    return
                out[i] = res

        threads = [threading.Thread(target=feed, args=(p,), daemon=True) for p in self._procs]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        if errors:
            raise RuntimeError(errors[0])
        return out

    def close(self):
        for p in self._procs:
            try:
                p.stdin.close()
            except OSError:
                pass
        for p in self._procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def serve(stdin=None, stdout=None) -> int:
    """A PyPy worker's loop: (module, function name) and a task in; (ok, result or traceback) out."""
    import importlib
    import traceback
    stdin = stdin or sys.stdin.buffer
    if stdout is None:                  # the results' pipe is ours: a print of a task goes to stderr
        stdout = os.fdopen(os.dup(1), "wb")
        os.dup2(2, 1)
        sys.stdout = sys.stderr
    while True:
        try:
            (mod, qual), task = _recv(stdin)
        except EOFError:
            return 0
        try:
            fn = getattr(importlib.import_module(mod), qual)
            res = (True, fn(task))
        except Exception:                                   # noqa: BLE001 - sent back to the driver
            res = (False, traceback.format_exc()[-3000:])
        _send(stdout, res)


# ---------------------------------------------------------------------------------------------- Ray
class RayPool:
    """The tasks as Ray tasks (one CPU each) on the cluster at ``address`` (``auto`` or HOST:PORT).

    The driver hands its own PYTHONPATH and EHS_ROOT to the workers (a runtime environment), so that a
    cluster on this machine, or on machines with the same checkout at the same path, imports the same
    packages and finds the same plug-ins."""

    def __init__(self, address: str):
        host = address.rsplit(":", 1)[0].strip("[]")
        if host in ("127.0.0.1", "localhost", "::1"):
            # a cluster on this machine's loopback (ray start ... with the same variable): Ray would
            # otherwise resolve the node's address to the machine's outward IP.  Ray reads it when it
            # is first imported: nothing of the project imports Ray before this
            if "ray" in sys.modules and os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER") != "0":
                raise RuntimeError(f"--ray {address}: Ray was imported before RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 "
                                   "was set; it would reach the cluster at this machine's outward address")
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        if address != "auto":
            import socket
            try:                # ray.init waits for a GCS that is not there for minutes: ask first
                port = int(address.rsplit(":", 1)[1])
                socket.create_connection((host, port), timeout=10.0).close()
            except (IndexError, ValueError):
                raise RuntimeError(f"--ray {address}: auto or HOST:PORT (the head's GCS port)") from None
            except OSError as e:
                raise RuntimeError(f"--ray {address}: no Ray cluster there ({e.strerror or e}); start one with "
                                   "'./ehs sh ray start --head' (docs/tuning.md)") from None
        try:
            import ray
        except ImportError:
            raise RuntimeError("--ray needs Ray: pip install 'ray==2.61.0' (scripts/requirements-wheels.lock "
                               "has it; ./ehs setup installs it)") from None
        self._ray = ray
        env = {k: os.environ[k] for k in ("PYTHONPATH", "EHS_ROOT", "AMENT_PREFIX_PATH") if k in os.environ}
        try:
            ray.init(address=address, runtime_env={"env_vars": env}, log_to_driver=False,
                     logging_level="warning", include_dashboard=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise RuntimeError(f"--ray {address}: no Ray cluster there ({e}); start one with "
                               "'./ehs sh ray start --head --node-ip-address 127.0.0.1' (docs/tuning.md)") from None
        self.workers = int(ray.cluster_resources().get("CPU", 1))
        self.name = f"the Ray cluster at {address} ({self.workers} CPUs)"
        self._remote = {}

    def map(self, fn, tasks: list) -> list:
        rf = self._remote.get(fn)
        if rf is None:
            rf = self._remote[fn] = self._ray.remote(num_cpus=1, max_retries=2)(fn)
        return self._ray.get([rf.remote(t) for t in tasks])

    def close(self):
        self._ray.shutdown()


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LocalRayCluster:
    """A Ray cluster on this machine's loopback only: ``ray start --head`` on 127.0.0.1 with ``cpus``
    worker slots, its own temporary directory, free ports and its own authentication token (Ray's token
    authentication, on by default since Ray 2.52).  ``stop()`` ends exactly this cluster's processes, not
    another Ray cluster of the machine (``ray stop`` would end them all).  What ``./ehs bench-studies``
    and the Ray test start; ``env`` is what a driver needs to reach it (the token, loopback addresses)."""

    def __init__(self, cpus: int = 2):
        self.cpus = cpus
        self.address = ""
        self.env: dict = {}
        self._tmp = ""

    def start(self, timeout: float = 180.0) -> str:
        import secrets
        import tempfile
        ray_exe = os.path.join(os.path.dirname(sys.executable), "ray")
        if not os.path.exists(ray_exe):
            raise RuntimeError("no 'ray' next to this Python: pip install 'ray==2.61.0' (./ehs setup installs it)")
        self._tmp = tempfile.mkdtemp(prefix="ehsray_", dir="/tmp")     # short: Ray's Unix socket paths
        port = _free_port()
        self.env = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",   # the node's address: loopback, not the outward IP
                    "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_TOKEN": secrets.token_hex(16)}
        cmd = [ray_exe, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
               "--num-cpus", str(self.cpus), "--include-dashboard", "false", "--disable-usage-stats",
               "--temp-dir", self._tmp,
               "--dashboard-port", str(_free_port()), "--dashboard-agent-listen-port", str(_free_port())]
        r = subprocess.run(cmd, env={**os.environ, **self.env}, capture_output=True, text=True, timeout=timeout)
        if r.returncode != 0:
            self.stop()
            raise RuntimeError(f"ray start failed ({r.returncode}): {(r.stderr or r.stdout)[-2000:]}")
        self.address = f"127.0.0.1:{port}"
        return self.address

    def pids(self) -> list:
        """This cluster's processes: those naming its temporary directory, and their descendants."""
        own, parent = set(), {}
        for d in os.listdir("/proc"):
            if not d.isdigit():
                continue
            try:
                with open(f"/proc/{d}/cmdline", "rb") as f:
                    cmd = f.read()
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            if self._tmp and self._tmp.encode() in cmd:
                own.add(int(d))
        grew = True
        while grew:
            kids = {p for p, pp in parent.items() if pp in own and p not in own}
            grew = bool(kids)
            own |= kids
        own.discard(os.getpid())
        return sorted(own)

    def stop(self, timeout: float = 30.0) -> list:
        """End the cluster (SIGTERM, then SIGKILL after ``timeout``); the pids still alive (none, normally)."""
        import shutil
        import signal
        import time
        if not self._tmp:
            return []
        pids = self.pids()
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for p in pids:
                try:
                    os.kill(p, sig)
                except ProcessLookupError:
                    pass
            t_end = time.monotonic() + timeout
            while time.monotonic() < t_end and any(os.path.exists(f"/proc/{p}") and _alive(p) for p in pids):
                time.sleep(0.1)
            pids = [p for p in pids if os.path.exists(f"/proc/{p}") and _alive(p)]
            if not pids:
                break
        shutil.rmtree(self._tmp, ignore_errors=True)
        return pids

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


def _alive(pid: int) -> bool:
    """Not a zombie (a killed child of ours that nobody reaped is gone for our purpose)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


INTERPRETERS = ("auto", "cpython", "pypy")


def add_options(ap, what: str = "runs") -> None:
    """--workers, --interpreter and --ray of a command whose ``what`` run on an executor (sweep, tune)."""
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local processes (default: all cores)")
    ap.add_argument("--interpreter", default="auto", choices=INTERPRETERS,
                    help="the local workers' Python (auto: PyPy where ./ehs setup made its venv; the same results)")
    ap.add_argument("--ray", default="", metavar="auto|HOST:PORT", help=f"run the {what} as Ray tasks on that cluster")


def make(workers: int = 1, interpreter: str = "auto", ray: str = ""):
    """The executor a command's options ask for (--workers N, --interpreter auto|cpython|pypy, --ray
    ADDRESS).  ``auto``: PyPy workers where ./ehs setup made the PyPy venv (the batch's accelerator: the
    same numbers, several times faster), else CPython; on Ray, CPython (the cluster's workers)."""
    if interpreter not in INTERPRETERS:
        raise RuntimeError(f"--interpreter {interpreter!r}: one of {', '.join(INTERPRETERS)}")
    if ray:
        if interpreter == "pypy":
            raise RuntimeError("--ray and --interpreter pypy: choose one (Ray's workers are CPython)")
        return RayPool(ray)
    if interpreter == "auto":
        from .pypy import interpreter as pypy_interpreter
        interpreter = "pypy" if pypy_interpreter() else "cpython"
    if interpreter == "pypy":
        return PyPyPool(max(1, workers))
    return LocalPool(workers) if workers > 1 else InProcess()


if __name__ == "__main__":
    raise SystemExit(serve())
