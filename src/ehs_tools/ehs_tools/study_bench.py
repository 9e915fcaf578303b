"""Throughput of the study executors on this machine (issue 20; figures, not a pass/fail test).

    ./ehs bench-studies [--study studies/ch4_robustness.yaml] [--samples 20] [--no-ray] [--json]

The same study's runs (default: the Ch. 4 robustness study cut to ``--samples`` draws per case) on every
executor of ehs_tools.workers in turn: one CPython process, a local pool of 1 and of 2 CPython processes,
a pool of 2 PyPy processes (where ./ehs setup made the PyPy venv), and a Ray cluster of 2 CPUs that this
command starts on 127.0.0.1 and stops again (LocalRayCluster).  Per executor: its start-up, the runs per
second once started, the speed-up over one process; and whether every executor computed the same run
for every point (the digests of the command and error columns).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from ehs_core import jsonio
from ehs_core.params import ConfigError

from . import sweep
from . import workers as W


def measure(name: str, make, tl: list) -> dict:
    t0 = time.perf_counter()
    ex = make()
    t1 = time.perf_counter()
    try:
        rows = ex.map(sweep.run_point, tl)
    finally:
        t2 = time.perf_counter()
        ex.close()
    return {"executor": name, "where": ex.name, "workers": ex.workers, "start_s": t1 - t0, "runs": len(rows),
            "seconds": t2 - t1, "runs_per_s": len(rows) / (t2 - t1), "digests": [r.get("digest") for r in rows],
            "errors": sum(1 for r in rows if r.get("error"))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs bench-studies", description=__doc__.split("\n\n")[0])
    ap.add_argument("--study", default="studies/ch4_robustness.yaml")
    ap.add_argument("--samples", type=int, default=20, help="draws per case (default 20)")
    ap.add_argument("--no-ray", action="store_true", help="leave the Ray cluster out")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        st = sweep.load_study(a.study)
    except ConfigError as e:
        print(f"ehs bench-studies: {e}", file=sys.stderr)
        return 2
    st["samples"] = a.samples
    tl = sweep.tasks(st)
    say = (lambda s: print(s, file=sys.stderr))
    say(f"ehs bench-studies: {len(tl)} runs of {st['name']} on each executor ...")
    plan = [("CPython, this process", lambda: W.InProcess()),
            ("CPython, pool of 1", lambda: W.LocalPool(1)),
            ("CPython, pool of 2", lambda: W.LocalPool(2))]
    from .pypy import interpreter
    if interpreter():
        plan.append(("PyPy, pool of 2", lambda: W.PyPyPool(2)))
    res = []
    for name, make in plan:
        say(f"  {name} ...")
        res.append(measure(name, make, tl))
    ray_note = ""
    if not a.no_ray:
        import importlib.util
        if importlib.util.find_spec("ray") is None:     # not imported here: Ray reads its environment once
            ray_note = "Ray is not installed: skipped"
        else:
            cl = W.LocalRayCluster(cpus=2)
            say("  Ray, a local cluster of 2 CPUs (ray start --head on 127.0.0.1) ...")
            t0 = time.perf_counter()
            try:
                addr = cl.start()
                t_up = time.perf_counter() - t0
                os.environ.update(cl.env)       # before the driver imports Ray: loopback addresses, the token
                r = measure("Ray, local cluster of 2 CPUs", lambda: W.RayPool(addr), tl)
                r["cluster_start_s"] = t_up
                res.append(r)
            finally:
                left = cl.stop()
                if left:
                    ray_note = f"Ray processes left after stop: {left}"
    ref = res[0]
    for r in res:
        r["speedup"] = r["runs_per_s"] / ref["runs_per_s"]
        r["same_as_one_process"] = r["digests"] == ref["digests"]
    out = {"study": st["name"], "runs": len(tl), "machine_cpus": os.cpu_count(), "executors": res,
           "identical": all(r["same_as_one_process"] for r in res), "note": ray_note}
    if a.json:
        for r in res:
            r.pop("digests")
        print(jsonio.dumps(out, indent=1))
        return 0
    print(f"\n{len(tl)} runs of {st['name']} ({st['samples']} draws x {len(st['cases'])} cases), {os.cpu_count()} CPUs:")
    print("| executor | start [s] | runs/s | speed-up | same runs as one process |\n|---|---:|---:|---:|---|")
    for r in res:
        start = r["start_s"] + r.get("cluster_start_s", 0.0)
        print(f"| {r['executor']} | {start:.1f} | {r['runs_per_s']:.2f} | {r['speedup']:.2f}x | "
              f"{'yes' if r['same_as_one_process'] else 'NO'} |")
    if ray_note:
        print(ray_note)
    return 0 if out["identical"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
