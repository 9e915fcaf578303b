"""Run a scenario as a lockstep closed loop across processes and report its metrics.

    ./ehs demo [SCENARIO.yaml] [--out DIR] [--no-rt] [--json]

1. validates the scenario with ehs_core (a bad file stops here, with the parameter named);
2. starts the plant node and the controller node as two processes (their installed
   executables, as ``ros2 run`` would), each pinned to its own CPU at SCHED_FIFO 10
   when the machine permits (``--no-rt`` to skip; a warning says when it cannot);
3. records ground truth, commands and controller state over the topics in this
   process;
4. computes M_e, mu_e, sigma_e (3.41)-(3.43), IAE and RMS over the steady-state
   window, the throughput in steps/s, and compares every command with the offline
   batch loop of ehs_core on the same scenario (they must be identical).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time
from pathlib import Path

from ehs_core.config import find_config, load_scenario
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_core.params import ConfigError
from ehs_core.simulation import run_offline
from ehs_core.trajectories import make_trajectory

from . import procs

DEFAULT_SCENARIO = "scenarios/ch5_slow_pid.yaml"


class Recorder:
    """A node that keeps, per sample, what the loop published (in this process)."""

    def __init__(self):
        import rclpy
        from ehs_msgs.msg import PlantTruth
        from rclpy.experimental import EventsExecutor
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import UInt64

        from ehs_ros import topics
        self.rclpy = rclpy
        rclpy.init(args=[])
        self.node = rclpy.create_node("ehs_demo_recorder")
        self.truth = {}
        self.done_at = None
        n = self.node
        # Ground truth only: every extra reader costs the loop.  PlantTruth carries the true angle
        # and the input u_{k-1} the plant applied (the command of sample k-1 after saturation);
        # the reference is evaluated here with the controller's own trajectory function.
        n.create_subscription(PlantTruth, topics.TRUTH, self._truth, topics.TELEMETRY)
        n.create_subscription(UInt64, topics.RUN_DONE, self._done, topics.LATCHED)
        self.plant_diag = {}
        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._diag, 100)
        self.ex = EventsExecutor()
        self.ex.add_node(n)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _truth(self, m):
        self.truth[m.sample] = (m.x1, m.u)

    def _diag(self, m):
        for st in m.status:
            if st.name.endswith(": plant"):
                self.plant_diag = {kv.key: kv.value for kv in st.values}

    def _done(self, m):
        self.done_at = m.data

    def _spin(self):
        while not self._stop and self.rclpy.ok():
            self.ex.spin_once(timeout_sec=0.05)

    def close(self):
        self._stop = True
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        if self.rclpy.ok():
            self.rclpy.shutdown()


def run(path: str, scn, out: Path, rt: bool = True, timeout: float = 600.0, log=print) -> dict:
    """Run the scenario ``scn`` (loaded from ``path``) across processes; return the result dictionary."""
    run_cfg = scn.plant.run
    if run_cfg.mode != "lockstep":
        raise ConfigError("run.mode", "the demo runs the lockstep mode")
    out.mkdir(parents=True, exist_ok=True)
    opts_p = procs.RtOptions(cpus=(0,), fifo_priority=10) if rt else procs.RtOptions()
    opts_c = procs.RtOptions(cpus=(1,), fifo_priority=10) if rt else procs.RtOptions()
    warn = procs.rt_check(opts_p) if rt else ""
    if warn:
        log(f"warning: {warn}")
        opts_p = opts_c = procs.RtOptions()
    # The recorder stays at normal priority: it yields to the loop and catches up from the
    # telemetry history (10 s deep) when the loop waits; samples it misses are counted.
    rec = Recorder()
    args = ["--ros-args", "--params-file", path]
    plant_args = args + ["-p", "lockstep.wait_for_telemetry:=1"]    # the recorder below
    n = run_cfg.n_samples
    try:
        plant = procs.start("ehs_plant_sim", "plant_node", plant_args, out / "plant.log", opts_p)
        ctrl = procs.start("ehs_controllers", "controller_node", args, out / "controller.log", opts_c)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if plant.poll() is not None and ctrl.poll() is not None:
                break
            time.sleep(0.05)
        else:
            plant.terminate()
            ctrl.terminate()
            raise RuntimeError(f"run did not finish within {timeout} s (logs in {out})")
        # let the recorder drain the last telemetry
        t1 = time.monotonic()
        while time.monotonic() - t1 < 5.0 and len(rec.truth) < n + 1:
            time.sleep(0.05)
    finally:
        rec.close()
    if plant.returncode != 0 or ctrl.returncode != 0:
        raise RuntimeError(f"plant exited {plant.returncode}, controller exited {ctrl.returncode}; "
                           f"see {out / 'plant.log'} and {out / 'controller.log'}")
    ks = sorted(rec.truth)
    missing = (n + 1) - len(ks)
    ref = make_trajectory(scn.controller.trajectory)
    t = [k * run_cfg.dt for k in ks]
    e = [rec.truth[k][0] - ref(tk).r for k, tk in zip(ks, t)]
    w0, w1 = run_cfg.window
    m = tracking_metrics(t, e, w0, w1).scaled(RAD2DEG)
    # measured by the plant from sample 0 to the end of the run, reported on /diagnostics
    steps_per_s = float(rec.plant_diag.get("steps_per_s", "nan"))
    # the same scenario as plain function calls
    off = run_offline(scn)
    # truth of sample k+1 carries the input held over [t_k, t_k+1]: the command answering k
    diffs = [abs(rec.truth[k + 1][1] - off.u[k]) for k in range(n) if k + 1 in rec.truth]
    identical = len(diffs) == n and max(diffs) == 0.0
    mo = tracking_metrics(off.t, off.e, w0, w1).scaled(RAD2DEG)
    result = {
        "scenario": run_cfg.name, "file": path, "samples": n + 1, "samples_missing_in_recording": missing,
        "window_s": [w0, w1], "metrics_deg": m.as_dict(), "offline_metrics_deg": mo.as_dict(),
        "steps_per_s": steps_per_s, "commands_identical_to_offline": identical,
        "max_command_difference": max(diffs) if diffs else math.nan,
        "rt": {"plant": vars(opts_p), "controller": vars(opts_c), "warning": warn},
        "logs": [str(out / "plant.log"), str(out / "controller.log")],
    }
    (out / "result.json").write_text(json.dumps(result, indent=2, default=list))
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="scenario YAML (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: runs/<name>-<time>)")
    ap.add_argument("--no-rt", action="store_true", help="do not pin CPUs or use SCHED_FIFO")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    root = Path(os.environ.get("EHS_ROOT", "."))
    try:
        path = str(find_config(a.scenario))
        scn = load_scenario(path)
        out = a.out or root / "runs" / f"{scn.plant.run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        res = run(path, scn, out, rt=not a.no_rt, log=lambda s: print(s, file=sys.stderr))
    except (ConfigError, RuntimeError) as e:
        print(f"ehs demo: {e}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(res, indent=2, default=list))
        return 0 if res["commands_identical_to_offline"] else 1
    m, mo = res["metrics_deg"], res["offline_metrics_deg"]
    print(f"\n{res['scenario']}: lockstep closed loop across 2 processes ({res['samples']} samples, "
          f"window {res['window_s'][0]:g}-{res['window_s'][1]:g} s)")
    print(f"  {'':22s} {'M_e [deg]':>10s} {'mu_e [deg]':>11s} {'sigma_e [deg]':>14s} {'IAE [deg s]':>12s} {'RMS [deg]':>10s}")
    for label, v in (("over topics", m), ("offline batch", mo)):
        print(f"  {label:22s} {v['M_e']:10.4f} {v['mu_e']:11.4f} {v['sigma_e']:14.4f} {v['iae']:12.4f} {v['rms']:10.4f}")
    print(f"  throughput: {res['steps_per_s']:.0f} steps/s; commands identical to the offline loop: "
          f"{'yes' if res['commands_identical_to_offline'] else 'NO (max diff %g)' % res['max_command_difference']}")
    if res["samples_missing_in_recording"]:
        print(f"  warning: {res['samples_missing_in_recording']} samples missing from the recording")
    print(f"  result: {out / 'result.json'}")
    return 0 if res["commands_identical_to_offline"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
