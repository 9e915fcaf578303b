"""The Python subcommands of ./ehs (run inside the built environment)."""
from __future__ import annotations

import sys

COMMANDS = {
    "demo": ("ehs_tools.demo", "the main job: the Ch. 4 slow comparison over the node graph, bags and report"),
    "experiment": ("ehs_tools.experiment", "compare controllers: one rosbag per run, then a report with plots"),
    "compare": ("ehs_tools.compare", "the comparison table and plots from recorded bags (any Jazzy bag with our topics)"),
    "bench": ("ehs_tools.bench", "timing benchmark: composed 1 kHz loop beside a bare loop, step costs, lockstep, offline"),
    "bench-safety": ("ehs_tools.safety_bench", "time from each injected fault to the safe output (docs/safety.md)"),
    "batch": ("ehs_tools.offline_batch", "offline batch of scenarios (no ROS); --pypy runs the same source under PyPy"),
    "convergence": ("ehs_tools.convergence", "integration-step convergence check of a scenario"),
    "reproduce": ("ehs_tools.reproduce", "the thesis's simulation tables beside the project's numbers"),
    "sampled": ("ehs_tools.sampled", "why a controller loses accuracy at 1 kHz, one change at a time (docs/sampled.md)"),
    "feasibility": ("ehs_tools.feasibility", "can an EHA parameter set produce the Ch. 6-7 experiments at all?"),
    "commission": ("ehs_hw_bridge.commission", "bring up a pump bench: link, transmitters, MD03, encoder, safety chain -> calibration YAML"),
    "identify": ("ehs_tools.identify", "the bench's model from its bags: a named parameter set with provenance, intervals, validation"),
    "ident-study": ("ehs_tools.ident_study", "Monte-Carlo acceptance study of ./ehs identify: test plants drawn far off the prior, scored against their truth"),
    "sweep": ("ehs_tools.sweep", "grid / Monte-Carlo study over scenario fields: many offline runs, a table and a report"),
    "tune": ("ehs_tools.tune", "gain tuning with Optuna over a Monte-Carlo set of plants; resumable; writes a TUNED overlay"),
    "bench-studies": ("ehs_tools.study_bench", "throughput of the study executors: 1 vs 2 processes, PyPy, a local Ray cluster"),
    "bag-check": ("ehs_record.bagcheck", "is every sample in the bag? each per-sample topic checked by sample number"),
    "bag-retime": ("ehs_record.retime", "a copy of a bag on the run's own sample time, for ros2 bag play at the run's rate"),
    "bag-repair": ("ehs_record.repair", "make a bag whose recorder died readable again (as ros2 bag reindex)"),
    "docs": ("ehs_tools.docs", "regenerate docs/parameters.md, docs/equations.md and the dependency graph (--check)"),
}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("help-more", "-h", "--help"):
        print("usage: ehs COMMAND [ARGS ...]   (./ehs COMMAND, or ros2 run ehs_tools ehs COMMAND; "
              "COMMAND --help for its own)\n\nPython subcommands of ./ehs:")
        for name, (_mod, doc) in COMMANDS.items():
            print(f"  {name:12s} {doc}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"ehs: unknown subcommand '{name}'; valid: setup, demo, test, run, sh, "
              f"{', '.join(n for n in COMMANDS if n != 'demo')} (./ehs --help)", file=sys.stderr)
        return 2
    import importlib
    return importlib.import_module(COMMANDS[name][0]).main(rest)


def entry(argv=None) -> int:
    """The process's entry point (``ehs`` console script, ``python -m ehs_tools.cli``): :func:`main`, then,
    the work done and printed, a DDS participant left for exit (experiment, demo) may not hang the
    exit (ehs_ros.teardown; a Fast DDS 2.14 teardown deadlock seen here).  The exit watchdog is armed
    only here, where the process ends: an in-process caller of :func:`main` is not killed 15 s after
    it returns (issue 31)."""
    code = main(argv)
    from ehs_ros.teardown import arm_exit_watchdog
    arm_exit_watchdog(int(code or 0))
    return code


if __name__ == "__main__":
    raise SystemExit(entry())
