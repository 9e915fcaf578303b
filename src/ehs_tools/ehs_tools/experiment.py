"""Run a controller comparison: one bag per configuration, then one report.

    ./ehs experiment config/experiments/ch4_slow.yaml [--out DIR] [--rt] [--json]

An experiment file::

    experiment:
      title: "Ch. 4 slow trajectory: DESMO-BC vs DESO-BC vs SESO-BC (Table 4-2)"
      scenario: scenarios/ch4_slow_desmo_bc.yaml   # base: plant, trajectory, run
      semantics: lockstep      # lockstep (the ROS graph, simulation) | realtime (wall clock, the bench)
      duration: 20.0           # optional: overrides run.duration
      windows: [[10.0, 20.0]]  # optional: steady-state windows [s]; default: the scenario's
      storage: mcap            # mcap | sqlite3
      runs:
        - label: DESMO-BC
          controller: {type: backstepping, params: {k1: 450.0}}    # optional overrides of the base
          observer: {type: desmo, params: {}}
        - label: DESO-BC
          scenario: scenarios/ch4_slow_deso_bc.yaml                 # or another scenario per run
        - label: DESO-OFRC TUNED
          scenario: scenarios/tune_ch7_case1_deso_ofrc.yaml
          overlay: overlays/ch7_case1_deso_ofrc_tuned.yaml           # parameters on top (./ehs tune writes them)
        - label: DESMO-BC over CAN
          plant: hw-emulated        # bridge_node + bench emulator on a virtual CAN bus (default: sim)

Every run is validated before the first starts (a bad name stops here, naming the
run and the parameter).  Each then runs as the node graph - plant node,
controller node and the recorder node, as separate processes - and writes
``bags/<label>``.  The report folder gets ``report.md``, ``metrics.csv``,
``metrics.json`` and ``plots/``, computed by ``ehs_tools.compare`` from the bags.
In lockstep the commands of each run are also checked against the offline batch
loop of ehs_core (they must be identical).
"""
from __future__ import annotations

import argparse
import copy
import math
import os
import re
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from ehs_core import jsonio
from ehs_core.files import find_config, load_top_mapping, load_yaml
from ehs_core.params import ConfigError, ParamSet, from_mapping, pfield
from ehs_runtime.scenario import apply_overlay_files, load_scenario

from ehs_record import bagio

from . import compare, procs

SEMANTICS = ("lockstep", "realtime")
KEYS = {"title", "scenario", "semantics", "duration", "windows", "storage", "runs", "name"}
RUN_KEYS = {"label", "scenario", "overlay", "controller", "observer", "plant"}
LABEL_MAX = 80                 # characters of a run's label
PLANTS = ("sim", "hw-emulated")


@dataclass
class RunSpec:
    label: str
    doc: dict            # the effective scenario document
    scenario_src: str
    plant: str = "sim"   # sim: plant_node; hw-emulated: bridge_node with the bench emulator on a virtual bus


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") or "run"


@dataclass(frozen=True)
class ExperimentParams(ParamSet):
    """The scalar keys of an ``experiment:`` mapping (``windows`` and ``runs`` are checked apart)."""
    title: str = pfield("", doc="the report's title (default: the file's name)")
    name: str = pfield("", doc="the report folder's name (default: the file's name)")
    scenario: str = pfield("", doc="base scenario of every run that names none")
    semantics: str = pfield("lockstep", doc="lockstep (the ROS graph in simulation) or realtime (wall clock)",
                            choices=SEMANTICS)
    duration: float = pfield(0.0, doc="overrides run.duration of every run (0 = each scenario's)", unit="s",
                             lo=0.0, hi=86400.0)
    storage: str = pfield("mcap", doc="bag storage", choices=("mcap", "sqlite3"))


def _windows(value, duration: float) -> list | None:
    """``windows`` as [(t0, t1), ...]: pairs of finite numbers with 0 <= t0 < t1 (<= duration if given)."""
    if value is None:
        return None
    if not isinstance(value, list) or not value:
        raise ConfigError("experiment.windows", f"a non-empty list of [t0, t1] pairs in seconds; got {value!r}")
    out = []
    for i, w in enumerate(value):
        where = f"experiment.windows[{i}]"
        if not (isinstance(w, list) and len(w) == 2):
            raise ConfigError(where, f"a pair [t0, t1] in seconds; got {w!r}")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in w):
            raise ConfigError(where, f"two finite numbers [t0, t1] in seconds; got {w!r}")
        t0, t1 = float(w[0]), float(w[1])
        if not 0.0 <= t0 < t1:
            raise ConfigError(where, f"needs 0 <= t0 < t1; got [{t0:g}, {t1:g}]")
        if duration and t1 > duration:
            raise ConfigError(where, f"ends after the run (duration {duration:g} s); got [{t0:g}, {t1:g}]")
        out.append((t0, t1))
    return out


def _scenario_doc(src, where: str) -> tuple[Path, dict]:
    """The scenario file ``src`` of a run as a mapping, or a ConfigError naming the run."""
    if not isinstance(src, str) or not src:
        raise ConfigError(f"{where}.scenario", f"a scenario file name; got {src!r}")
    try:
        sp = find_config(src)
        sdoc = load_yaml(sp)
    except ConfigError as e:
        raise ConfigError(f"{where}.scenario", e.message) from None
    if not isinstance(sdoc, dict) or not sdoc:
        raise ConfigError(f"{where}.scenario", f"{sp} is empty or not a scenario (a ROS parameters file with "
                                               "'/**', 'ehs_plant' and 'ehs_controller' sections)")
    for key, sec in sdoc.items():
        if not isinstance(sec, dict) or not isinstance(sec.get("ros__parameters", {}), dict):
            raise ConfigError(f"{where}.scenario", f"{sp}: section '{key}' needs a 'ros__parameters' mapping")
    return sp, copy.deepcopy(sdoc)


def load_experiment(path: str) -> tuple[dict, list[RunSpec]]:
    """Parse and validate an experiment file (every run's scenario included): any fault is a
    ConfigError naming the key."""
    p, ex = load_top_mapping(path, "experiment", KEYS)
    runs = ex.pop("runs", None)
    windows_doc = ex.pop("windows", None)
    e = from_mapping(ExperimentParams, ex, "experiment")
    sem, storage = e.semantics, e.storage
    windows = _windows(windows_doc, e.duration)
    if not isinstance(runs, list) or not runs:
        raise ConfigError("experiment.runs", "needs a list of runs (label, scenario/controller/observer)")
    specs, labels = [], set()
    for i, r in enumerate(runs):
        where = f"experiment.runs[{i}]"
        if not isinstance(r, dict) or "label" not in r:
            raise ConfigError(where, "each run needs a 'label'")
        bad = set(r) - RUN_KEYS
        if bad:
            raise ConfigError(f"{where}.{sorted(map(str, bad))[0]}", f"unknown key; valid: {', '.join(sorted(RUN_KEYS))}")
        label = r["label"]
        if not isinstance(label, (str, int, float)) or isinstance(label, bool) or not str(label).strip():
            raise ConfigError(f"{where}.label", f"a name for the run; got {label!r}")
        label = str(label)
        if len(label) > LABEL_MAX:
            # it names the run's bag folder and file names (a file name holds at most 255 bytes): CI's fuzzing
            # found a long label ending in an OSError traceback
            raise ConfigError(f"{where}.label", f"at most {LABEL_MAX} characters (it names the run's bag folder); "
                              f"got {len(label)}")
        if _slug(label) in labels:
            raise ConfigError(f"{where}.label", f"'{label}' used twice")
        labels.add(_slug(label))
        plant = r.get("plant", "sim")
        if plant not in PLANTS:
            raise ConfigError(f"{where}.plant", f"unknown plant {plant!r}; valid: {', '.join(PLANTS)}")
        sp, sdoc = _scenario_doc(r.get("scenario", e.scenario) or None, where)
        if "overlay" in r:
            sdoc = apply_overlay_files(sdoc, r["overlay"], f"{where}.overlay")
        ctrl = sdoc.setdefault("ehs_controller", {}).setdefault("ros__parameters", {}) or {}
        sdoc["ehs_controller"]["ros__parameters"] = ctrl
        for key in ("controller", "observer"):
            if key in r:
                over = r[key]
                if not isinstance(over, dict) or not isinstance(over.get("params", {}) or {}, dict):
                    raise ConfigError(f"{where}.{key}", "a mapping: {type: NAME, params: {...}}")
                base = ctrl.get(key) or {}
                if over.get("type", base.get("type")) == base.get("type"):
                    # same algorithm: the run's params update the scenario's
                    merged = {**copy.deepcopy(base), **{k: v for k, v in over.items() if k != "params"}}
                    merged["params"] = {**copy.deepcopy(base.get("params") or {}), **(over.get("params") or {})}
                else:
                    merged = copy.deepcopy(over)        # another algorithm: its own params only
                ctrl[key] = merged
        shared = sdoc.setdefault("/**", {}).setdefault("ros__parameters", {})
        runp = shared.setdefault("run", {})
        if not isinstance(runp, dict):
            raise ConfigError(f"{where}.scenario", f"{sp}: run is not a mapping")
        runp["mode"] = "lockstep" if sem == "lockstep" else "realtime"
        runp["name"] = _slug(label)
        if e.duration:
            runp["duration"] = e.duration
        if windows:
            runp["window_t0"], runp["window_t1"] = windows[0]
        elif e.duration and runp.get("window_t0", 0.0) >= runp["duration"]:
            runp["window_t0"], runp["window_t1"] = runp["duration"] / 2, runp["duration"]
        # validate now, with the run named in the error
        tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"ehs_exp_{os.getpid()}_{_slug(label)}.yaml"
        tmp.write_text(yaml.safe_dump(sdoc, sort_keys=False))
        try:
            load_scenario(str(tmp))
        except ConfigError as err:
            raise ConfigError(err.path, f"run '{label}': {err.message}") from None
        finally:
            tmp.unlink(missing_ok=True)
        if plant == "hw-emulated":
            if sem != "lockstep":
                raise ConfigError(f"{where}.plant", "hw-emulated runs in lockstep here (the emulator steps on commands)")
            br = sdoc.setdefault("ehs_bridge", {}).setdefault("ros__parameters", {})
            br.setdefault("can", {"interface": "virtual", "channel": f"ehs_{_slug(label)}"})
            # lockstep is paced by the recorder: the real-time watchdogs are relaxed to seconds; and no
            # re-arm ramp at the start: the run is compared with the sim plant's, which has none (the ramp
            # is the bench's guard against a reset or a late controller stepping the pump, docs/safety.md)
            br.setdefault("safety", {"command_timeout": 1.0, "sensor_timeout": 2.0, "board_timeout": 2.0,
                                     "rearm_ramp": 0.0})
            br["emulator"] = {"enabled": True, "scenario": "<this file>", "wait_for_subscribers": 2}
        specs.append(RunSpec(label, sdoc, str(sp), plant))
    meta = {"title": e.title or Path(p).stem, "semantics": sem, "storage": storage, "windows": windows,
            "file": str(p), "name": e.name or Path(p).stem}
    return meta, specs


def prepare_out(out: Path) -> None:
    """Create the report folder, or a ConfigError saying why it cannot be (exists with bags,
    not writable, not a folder)."""
    if (out / "bags").exists() and any((out / "bags").iterdir()):
        raise ConfigError("--out", f"{out} already holds bags; choose a new folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".ehs_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ConfigError("--out", f"cannot write the report folder {out}: {err.strerror or err}") from None


class Progress:
    """The plant's sample counter from /diagnostics (1 Hz), shown as a bar on stderr."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node("ehs_experiment_progress", context=self.ctx)
        self.sample = 0
        self.steps_per_s = math.nan
        self._shown = None
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 10)
        self.ex = EventsExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._stop = False
        self._t = threading.Thread(target=self._spin, daemon=True)
        self._t.start()

    def show(self, i, n_runs, label, k, n, t0, final=False):
        """On a terminal: one bar redrawn in place; in a log: a line per 25 %."""
        pct = int(100 * min(1.0, k / n)) if n else 100
        tty = sys.stderr.isatty()
        step = 1 if tty else 25
        if not final and self._shown == (i, pct // step):
            return
        self._shown = (i, pct // step)
        text = _bar(i, n_runs, label, k, n, t0)
        if tty:
            print("\r" + text, end="\n" if final else "", file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)

    def _diag(self, m):
        for st in m.status:
            if st.name.endswith(": plant") or st.name.endswith(": bridge"):
                kv = {v.key: v.value for v in st.values}
                try:
                    self.sample = int(kv.get("sample", self.sample))
                    self.steps_per_s = float(kv.get("steps_per_s", "nan"))
                except ValueError:
                    pass

    def _spin(self):
        while not self._stop and self.ctx.ok():
            self.ex.spin_once(timeout_sec=0.1)

    def close(self):
        """Stop listening; the node and its DDS participant are destroyed at process exit, after
        the report is written (ehs_tools.cli bounds that teardown: ehs_ros.teardown)."""
        self._stop = True
        self._t.join(timeout=2.0)
        import atexit
        atexit.register(self._destroy)

    def _destroy(self):
        try:
            self.node.destroy_node()
            self.rclpy.shutdown(context=self.ctx)
        except Exception:  # noqa: BLE001 - at exit: nothing left to protect
            pass


def _bar(i: int, n_runs: int, label: str, k: int, n: int, t0: float) -> str:
    frac = min(1.0, k / n) if n else 1.0
    w = 30
    return (f"[{i}/{n_runs}] {label:14s} |{'#' * int(frac * w):{w}s}| {100 * frac:5.1f} % "
            f"({time.monotonic() - t0:5.1f} s)")


def run_one(spec: RunSpec, i: int, n_runs: int, out: Path, storage: str, rt: bool, progress: Progress | None,
            timeout: float = 1800.0) -> dict:
    slug = _slug(spec.label)
    sdir = out / "scenarios"
    sdir.mkdir(parents=True, exist_ok=True)
    spath = sdir / f"{slug}.yaml"
    if spec.plant == "hw-emulated":
        spec.doc["ehs_bridge"]["ros__parameters"]["emulator"]["scenario"] = str(spath.resolve())
    spath.write_text(f"# experiment run '{spec.label}', from {spec.scenario_src}\n"
                     + yaml.safe_dump(spec.doc, sort_keys=False))
    scn = load_scenario(str(spath))
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    bag = out / "bags" / slug
    bag.parent.mkdir(parents=True, exist_ok=True)
    obs = scn.controller.observer_type
    # Normal scheduling by default: the loop is paced by the recorder here, and a SCHED_FIFO process
    # whose DDS threads share its priority can starve its own executor (measured: a livelock).
    opts_p = procs.RtOptions(cpus=(0,), fifo_priority=10) if rt else procs.RtOptions()
    opts_c = procs.RtOptions(cpus=(1,), fifo_priority=10) if rt else procs.RtOptions()
    if rt and procs.rt_check(opts_p):
        opts_p = opts_c = procs.RtOptions()
    args = ["--ros-args", "--params-file", str(spath)]
    rec_args = ["--ros-args", "-p", f"out:={bag}", "-p", f"storage:={storage}", "-p", f"scenario:={spath}",
                "-p", f"label:={spec.label}"]
    if obs != "none":
        rec_args += ["-p", f"estimates:=[{obs}]"]
    n = scn.plant.run.n_samples
    t0 = time.monotonic()
    rec = procs.start("ehs_record", "recorder", rec_args, logs / f"{slug}_recorder.log")
    plant = ctrl = None
    try:
        if spec.plant == "hw-emulated":
            plant = procs.start("ehs_hw_bridge", "bridge_node", args, logs / f"{slug}_plant.log", opts_p)
        else:
            plant = procs.start("ehs_plant_sim", "plant_node",
                                args + ["-p", "lockstep.wait_for_telemetry:=1", "-p", "lockstep.wait_for_subscribers:=2"],
                                logs / f"{slug}_plant.log", opts_p)
        ctrl = procs.start("ehs_controllers", "controller_node", args, logs / f"{slug}_controller.log", opts_c)
        if progress:
            progress.sample = 0
        while time.monotonic() - t0 < timeout:
            if plant.poll() is not None and ctrl.poll() is not None:
                break
            if rec.poll() not in (None, 0):
                raise RuntimeError(f"run '{spec.label}': the recorder exited ({rec.returncode}); "
                                   f"see {logs / (slug + '_recorder.log')}")
            if progress:
                progress.show(i, n_runs, spec.label, progress.sample, n, t0)
            time.sleep(0.2)
        else:
            raise RuntimeError(f"run '{spec.label}' did not finish within {timeout} s")
        if plant.returncode != 0 or ctrl.returncode != 0:
            raise RuntimeError(f"run '{spec.label}': plant exited {plant.returncode}, controller exited "
                               f"{ctrl.returncode}; logs in {logs}")
        try:
            rec.wait(timeout=30)       # closes its bag once run_done is seen and telemetry is quiet
        except Exception:  # noqa: BLE001
            rec.terminate()
            rec.wait(timeout=10)
        if progress:
            progress.show(i, n_runs, spec.label, n, n, t0, final=True)
    finally:
        for p in (plant, ctrl, rec):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except Exception:  # noqa: BLE001
                    p.kill()
    return {"label": spec.label, "bag": str(bag), "scenario": str(spath), "plant": spec.plant,
            "wall_s": time.monotonic() - t0,
            "samples": n + 1, "steps_per_s": progress.steps_per_s if progress else None}


def offline_check(scn_path: str, bag: str) -> dict:
    """Lockstep over topics vs the offline batch loop on the same scenario: identical commands?"""
    from ehs_runtime.runners import run_offline
    off = run_offline(load_scenario(scn_path))
    r = bagio.read_run(bag)
    cmds = dict(zip(r.k, r.u))
    diffs = [abs(cmds[k] - off.u[k]) for k in range(len(off.u)) if k in cmds]
    return {"identical": len(diffs) == len(off.u) and (max(diffs) if diffs else 1.0) == 0.0,
            "samples_compared": len(diffs), "samples_offline": len(off.u),
            "max_difference": max(diffs) if diffs else None}


def isolate_graph(log=print) -> str:
    """A simulated experiment must never meet another graph (a bench on the lab network, another
    run): unless the user chose a ROS_DOMAIN_ID, take a random one and keep discovery on this host."""
    if "ROS_DOMAIN_ID" in os.environ:
        return os.environ["ROS_DOMAIN_ID"]
    import random
    dom = str(random.Random().randrange(101, 200))
    os.environ["ROS_DOMAIN_ID"] = dom
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    log(f"ROS_DOMAIN_ID={dom} (private to this run; set ROS_DOMAIN_ID to watch it from elsewhere)")
    return dom


def run_experiment(path: str, out: Path | None = None, rt: bool = False, check_offline: bool = True) -> dict:
    meta, specs = load_experiment(path)
    if meta["semantics"] == "lockstep":
        isolate_graph(lambda s: print(s, file=sys.stderr))
    root = Path(os.environ.get("EHS_ROOT", "."))
    out = out or root / "runs" / f"{meta['name']}-{time.strftime('%Y%m%d-%H%M%S')}"
    prepare_out(out)
    print(f"experiment: {meta['title']} ({len(specs)} runs, {meta['semantics']}) -> {out}", file=sys.stderr)
    progress = Progress()
    runs = []
    try:
        for i, spec in enumerate(specs, 1):
            runs.append(run_one(spec, i, len(specs), out, meta["storage"], rt, progress))
    finally:
        progress.close()
    checks = {}
    if check_offline and meta["semantics"] == "lockstep":
        for r in runs:
            if r["plant"] == "sim":      # through the hardware path the MD03 and encoder quantize: not comparable
                checks[r["label"]] = offline_check(r["scenario"], r["bag"])
    extra = {"experiment": meta, "runs_meta": runs, "lockstep_vs_offline": checks}
    result = compare.write_report([r["bag"] for r in runs], out, meta["windows"], meta["title"], extra)
    if checks:
        with open(out / "report.md", "a") as f:
            f.write("\nLockstep over topics vs the offline batch loop (ehs_core), command by command: "
                    + ", ".join(f"{k}: {'identical' if v['identical'] else 'DIFFERENT'}" for k, v in checks.items())
                    + "\n")
    result["out"] = str(out)
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs experiment", description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="experiment YAML (e.g. config/experiments/ch4_slow.yaml)")
    ap.add_argument("--out", type=Path, default=None, help="report folder (default: runs/<name>-<time>)")
    ap.add_argument("--rt", action="store_true", help="pin plant and controller to one CPU each at SCHED_FIFO 10")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")
    a = ap.parse_args(argv)
    try:
        res = run_experiment(a.file, a.out, rt=a.rt)
    except (ConfigError, RuntimeError, bagio.BagError, compare.CompareError) as e:
        print(f"\nehs experiment: {e}", file=sys.stderr)
        return 2
    if a.json:
        print(jsonio.dumps(res, indent=2))
    else:
        print(compare.markdown(res, res["experiment"]["title"]), end="")
        for r in res["runs_meta"]:
            v = res["lockstep_vs_offline"].get(r["label"])
            same = "" if v is None else (", commands identical to the offline loop" if v["identical"]
                                         else ", commands DIFFER from the offline loop")
            print(f"  {r['label']}: {r['samples']} samples, {r['steps_per_s']:.0f} steps/s{same}")
        print(f"report: {Path(res['out']) / 'report.md'}")
    ok = all(v["identical"] for v in res["lockstep_vs_offline"].values())
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
