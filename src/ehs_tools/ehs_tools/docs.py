"""The reference documentation generated from the code, and the checks that keep it true.

    ./ehs docs [--check]        # write (or, with --check, compare) the generated docs and layouts

* ``docs/parameters.md`` - every parameter of every node and of every registered plug-in, from
  the ``pfield`` metadata: default, unit, range, runtime or read-only, doc;
* ``docs/equations.md`` - each thesis equation cited in the code, with the functions and
  classes that implement it (from the docstrings and comments);
* the package dependency graph in ``docs/architecture.md`` (between its ``deps`` markers), read
  from the imports of every module, launch files included;
* the catalogue of ``docs/usage.md`` (between its ``catalogue`` markers): every registered plant
  model, observer and controller, and every experiment file;
* the live-plot layouts in ``config/layouts`` (PlotJuggler XML, Foxglove JSON; :mod:`.layouts`).

``--check`` exits 1 naming each stale file (tests/architecture/test_docs.py runs it).  The
import scan (:func:`imports_by_package`) is also what the layering tests read.
"""
from __future__ import annotations

import argparse
import ast
import os
import io
import re
import sys
import tokenize
from dataclasses import MISSING
from pathlib import Path

ROOT = Path(os.environ.get("EHS_ROOT") or Path(__file__).resolve().parents[3])   # the source checkout
SRC = ROOT / "src"
DOCS = ROOT / "docs"
OWN_PREFIX = "ehs_"
# Python imports that are not project packages, and the rosdep key (or pip name) that provides them
EXTERNAL_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "can": "python3-can",
                 "matplotlib": "python3-matplotlib", "scipy": "python3-scipy", "cantools": "pip:cantools",
                 "rosbags": "pip:rosbags", "optuna": "pip:optuna", "ray": "pip:ray"}


# ----------------------------------------------------------------------------- the import scan
def packages() -> list[str]:
    """The project's Python packages (src/<name>/<name>/), ehs_msgs (CMake) excluded."""
    return sorted(p.name for p in SRC.iterdir() if (p / p.name / "__init__.py").exists())


def package_files(pkg: str) -> list[Path]:
    """Every Python file a package ships: its modules and its launch files."""
    base = SRC / pkg
    return sorted((base / pkg).rglob("*.py")) + sorted((base / "launch").glob("*.py"))


def file_imports(path: Path) -> set[str]:
    """Top-level names of every absolute import in ``path`` (function-local imports included).  A
    launch file also depends on every package whose executable it starts: ``Node(package="X")``
    and ``["ros2", "run", "X", ...]``."""
    out = set()
    launch = path.name.endswith(".launch.py")
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
        elif launch and isinstance(node, ast.Call):
            out.update(k.value.value for k in node.keywords if k.arg == "package"
                       and isinstance(k.value, ast.Constant) and isinstance(k.value.value, str))
        elif launch and isinstance(node, ast.List) and len(node.elts) >= 3 and all(
                isinstance(e, ast.Constant) for e in node.elts[:3]) and [e.value for e in node.elts[:2]] == ["ros2", "run"]:
            out.add(node.elts[2].value)
    return out


def shipped_modules() -> dict[str, str]:
    """{top-level Python package: the project package that installs it}: each package's own, and the
    others it ships beside it (ehs_hw_bridge installs the firmware's ehs_fw, firmware/ehs_fw)."""
    out = {}
    for pkg in packages():
        for d in (SRC / pkg).iterdir():
            if (d / "__init__.py").exists():
                out[d.name] = pkg
    return out


def imports_by_package() -> dict[str, set[str]]:
    """{package: every non-stdlib top-level module it imports, other than its own; a module another
    project package ships is named by that package}."""
    std = set(sys.stdlib_module_names)
    ships = shipped_modules()
    out = {}
    for pkg in packages():
        names = set()
        for f in package_files(pkg):
            names |= file_imports(f)
        names = {ships.get(n, n) for n in names if n not in std}
        out[pkg] = {n for n in names if n != pkg}
    return out


def project_graph() -> dict[str, set[str]]:
    """{package: the project packages it imports}."""
    own = set(packages()) | {"ehs_msgs"}
    return {p: {m for m in mods if m in own} for p, mods in imports_by_package().items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every dependency cycle (as a path that returns to its start); empty for a DAG."""
    found, state = [], {}

    def visit(n, path):
        state[n] = "open"
        for m in sorted(graph.get(n, ())):
            if state.get(m) == "open":
                found.append(path[path.index(m):] + [m])
            elif m not in state:
                visit(m, path + [m])
        state[n] = "done"
    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    return found


def layers(graph: dict[str, set[str]]) -> list[list[str]]:
    """The packages by layer: layer 0 imports no project package, layer n only layers below it."""
    level = {}

    def depth(n):
        if n not in level:
            level[n] = 1 + max((depth(m) for m in graph.get(n, ()) if m in graph), default=-1)
        return level[n]
    for n in graph:
        depth(n)
    out = [[] for _ in range(max(level.values()) + 1)] if level else []
    for n, d in sorted(level.items()):
        out[d].append(n)
    return out


def dependency_section() -> str:
    """The generated dependency graph of docs/architecture.md."""
    g = project_graph()
    lines = ["<!-- deps:begin (generated by ./ehs docs from the imports; do not edit) -->", "",
             "| layer | package | imports (project packages) |", "|---|---|---|"]
    for i, layer in enumerate(layers(g)):
        for p in layer:
            lines.append(f"| {i} | `{p}` | {', '.join(f'`{m}`' for m in sorted(g[p])) or '-'} |")
    lines += ["", "<!-- deps:end -->"]
    return "\n".join(lines)


# ------------------------------------------------------------------------- parameters.md
def _fmt_default(v) -> str:
    if v is MISSING:
        return "required"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "[" + ", ".join(_fmt_default(x) for x in v) + "]"
    if isinstance(v, str):
        return f"'{v}'" if v else "''"
    return str(v).lower() if isinstance(v, bool) else str(v)


def _fmt_range(s) -> str:
    if s.choices:
        return " \\| ".join(_fmt_default(c) for c in s.choices)
    return s.range_text


def _table(rows) -> list[str]:
    out = ["| parameter | type | default | unit | range | live | description |", "|---|---|---|---|---|---|---|"]
    for s in rows:
        tp = getattr(s.type, "__name__", str(s.type)).replace("tuple", "list")
        doc = s.doc.replace("|", "\\|").replace("\n", " ")
        out.append(f"| `{s.name}` | {tp} | {_fmt_default(s.default)} | {s.unit} | {_fmt_range(s)} | "
                   f"{'yes' if s.runtime else 'read-only'} | {doc} |")
    return out


def parameters_md() -> str:
    from ehs_core import schema
    from ehs_core.disturbances import DisturbanceParams
    from ehs_core.excitation import ExcitationParams
    from ehs_core.params import specs
    from ehs_core.registry import CONTROLLERS, OBSERVERS, PLANTS
    from ehs_core.safety import GuardParams
    from ehs_core.sensors import SensorParams
    from ehs_core.trajectories import TrajectoryParams
    from ehs_hw_bridge.bridge_config import BRIDGE_GROUPS
    from ehs_record.recorder_node import RecorderParams
    from ehs_record.tap import TapParams
    from ehs_runtime.rt import RtParams

    def group(title, cls, prefix, note=""):
        return [f"#### `{prefix}*` - {title}", ""] + ([note, ""] if note else []) + _table(specs(cls, prefix)) + [""]

    plants = " \\| ".join(PLANTS.names())
    model_note = ("The parameters of the chosen plant model: see [Plant models](#plant-models). `param_set` "
                  "names a set in config/plants; `params` overrides single values of it.")
    L = ["# Parameters", "",
         "Generated by `./ehs docs` from the `pfield` declarations in the code; a test fails when this file is "
         "stale.  Every parameter is a ROS parameter of its node, declared with this description, unit and "
         "range (`ros2 param describe`).  *live* = yes: `ros2 param set` is validated and applied at the next "
         "sample; read-only: fixed for the run (structural choices), refused with the reason.", "",
         "Scenario files are ROS parameter files: `/**` holds `run.*` and `model.*` for every node, each node "
         "section its own groups.  On the command line values are YAML: `ros2 param set ... 1.0e+12` and `.nan` "
         "are numbers, `1e12` and `nan` reach the node as strings (refused: wrong type).", "",
         "### Upper bounds of the gains", "",
         "Every live gain of every controller and observer has a finite upper bound, so that a typo "
         "(`1.0e+12`) is refused by `ros2 param set` and by the scenario loader instead of reaching the "
         "actuator.  The bounds are ceilings of what any bench here can realise, far above the thesis's "
         "values (labelled by their reason, not tuned):", "",
         "* rates and bandwidths in 1/s or rad/s (backstepping/DSC k1-k3, sliding surfaces, observer "
         "bandwidths omega and DOB gains, leakage rates, the anti-windup gain): 1e6 - the inverse of the "
         "shortest sample period a run may have (`run.dt` >= 1 us); no sampled loop realises faster dynamics;",
         "* time constants (filters, UDE, NN-DOB, the PID's derivative filter): 1e3 s, longer than any run;",
         "* PID: `kp` 1e8 u/rad - one count of the bench's encoder (2 pi / 20,000 rad) would then ask for "
         "3e4 V or rad/s, a hundred times any actuator's range here; `ki` 1e11 u/(rad s) (that `kp` over a "
         "1-ms integral time), `kd` and the velocity feed-forward `kv` 1e5 u s/rad (that `kp` times 1 ms);",
         "* switching gains: an observer's velocity-like switching gain 1e4 rad/s (ESMO eta, DESMO eta1), "
         "DESMO eta2 1e12 rad/s^3, NN-SMC eta1 1e8, super-twisting l1 1e8 and l2 1e12 (command units), "
         "boundary layers at most one revolution (6.3 rad) or 1e8 rad/s^2;",
         "* adaptation: learning rates and sigma-leakages 1e6, the NN-DOB's g2 floor 1e12; the open-loop "
         "test signal's amplitude and offset +-1e4 (V or rad/s; the output limit clips them anyway).", "",
         "## Shared by every node (`/**`)", ""]
    L += group("the run", schema.RunParams, "run.")
    L += ["#### `model.*` - the nominal model", "", model_note, "",
          "| parameter | type | default | unit | range | live | description |", "|---|---|---|---|---|---|---|",
          f"| `model.type` | str | required |  | {plants} | read-only | model of the plant "
          "(2.6) or (2.15) |",
          "| `model.param_set` | str | required |  |  | read-only | named parameter set (config/plants) |",
          "| `model.accept_unidentified` | bool | false |  |  | read-only | take a param_set that ./ehs identify "
          "wrote as NOT IDENTIFIED (refused otherwise) |",
          "| `model.params.*` |  |  |  |  | yes | overrides of the set's values |", ""]
    L += ["## `ehs_plant` - the simulated plant (plant_node; the sim I/O of rt_loop)", ""]
    L += group("the true plant", schema.PlantSection, "plant.",
               "`plant.params.*` overrides the true set's values (the model's parameters).")
    L += group("injected disturbances (3.45)-(3.46), (4.39), (5.49)", DisturbanceParams, "disturbance.")
    L += group("sensor models", SensorParams, "sensors.")
    L += group("lockstep and real-time protocol", schema.LockstepParams, "lockstep.")
    L += ["## `ehs_controller` - the controller (controller_node; the control of rt_loop)", ""]
    L += group("the reference", TrajectoryParams, "trajectory.")
    L += ["#### `controller.*`, `observer.*` - the algorithms", "",
          f"`controller.type` (read-only): {', '.join(f'`{n}`' for n in CONTROLLERS.names())}; "
          "`controller.params.*`: see [Controllers](#controllers).", "",
          f"`observer.type` (read-only, default `none`): {', '.join(f'`{n}`' for n in OBSERVERS.names())}; "
          "`observer.params.*`: see [Observers](#observers).", ""]
    L += group("the input guard", GuardParams, "guard.")
    L += group("the output", schema.OutputParams, "output.")
    L += group("the input excitation (closed-loop identification; docs/identification.md)", ExcitationParams,
               "excitation.")
    L += ["## `ehs_observer` - a shadow observer (observer_node)", "",
          "`observer.type`, `observer.params.*` as for the controller, and `name` (read-only): the label of the "
          "output topic `ehs/estimate/<name>` (default: the observer type); `guard.*` as for the controller: "
          "a sample the input guard refuses (NaN, invalid, implausible, a counter or stamp that does not "
          "advance) is not estimated on, and the log says why.", ""]
    L += ["## `ehs_bridge` - the CAN bridge (bridge_node; the bench I/O of rt_loop)", ""]
    for prefix, title, cls in BRIDGE_GROUPS:
        L += group(title, cls, prefix)
    L += ["`autostart` (bool, default true, read-only): configure and activate at start (lifecycle).", ""]
    L += ["## `ehs_rt` - the composed real-time loop (rt_loop)", ""]
    L += group("the loop", RtParams, "")
    L += ["## `ehs_recorder` - the recorder (ehs_record/recorder)", ""]
    L += group("recording", RecorderParams, "")
    L += ["## `ehs_tap` - the telemetry tap (ehs_record/telemetry_tap; started by rt_loop with `telemetry: ring`)", ""]
    L += group("the ring's reader", TapParams, "")
    L += ["## Plant models", ""]
    for name, cls in PLANTS.all().items():
        L += [f"### `{name}` ({cls.__module__}.{cls.__qualname__}; input: {cls.input_kind})", "",
              *_table(specs(cls.Params, "params.")), ""]
    for title, reg in (("Observers", OBSERVERS), ("Controllers", CONTROLLERS)):
        L += [f"## {title}", ""]
        for name, cls in reg.all().items():
            rows = specs(cls.Params, "params.")
            L += [f"### `{name}` ({reg.origin(name)})", ""]
            L += _table(rows) if rows else ["No parameters."]
            L.append("")
    return "\n".join(L).rstrip() + "\n"


# -------------------------------------------------------------------------- equations.md
EQ = re.compile(r"\(([2-8])\.(\d{1,2})\)")
EQ_RANGE = re.compile(r"\(([2-8])\.(\d{1,2})\)\s*-\s*\(\1\.(\d{1,2})\)")


def _eq_refs(text: str) -> set[tuple[int, int]]:
    refs = {(int(a), int(b)) for a, b in EQ.findall(text)}
    for ch, a, b in EQ_RANGE.findall(text):
        refs |= {(int(ch), i) for i in range(int(a), int(b) + 1)}
    return refs


def _citations(path: Path, module: str) -> dict[tuple[int, int], set[str]]:
    """{equation: qualified names} for the docstrings and comments of one file; a reference is
    attributed to the innermost function or class around it (the module for module text)."""
    src = path.read_text()
    tree = ast.parse(src, str(path))
    spans = []                      # (first line, last line, qualname)

    def walk(node, prefix):
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                q = f"{prefix}{ch.name}"
                spans.append((ch.lineno, ch.end_lineno, q))
                walk(ch, q + ".")
            else:
                walk(ch, prefix)
    walk(tree, "")

    def owner(line):
        inner = [s for s in spans if s[0] <= line <= s[1]]
        return min(inner, key=lambda s: s[1] - s[0])[2] if inner else ""

    out: dict = {}

    def add(text, line):
        q = owner(line)
        for ref in _eq_refs(text):
            out.setdefault(ref, set()).add(f"{module}.{q}" if q else module)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                add(doc, node.body[0].lineno)
        elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            for kw in node.value.keywords:       # pfield(doc="... (5.15)")
                if kw.arg == "doc" and isinstance(kw.value, ast.Constant) and isinstance(kw.value.value, str):
                    add(kw.value.value, node.lineno)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.value, ast.Call):
            for kw in node.value.keywords:
                if kw.arg == "doc" and isinstance(kw.value, ast.Constant) and isinstance(kw.value.value, str):
                    add(kw.value.value, node.lineno)
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            add(tok.string, tok.start[0])
    return out


def equation_map() -> dict[tuple[int, int], set[str]]:
    """{(chapter, n): {module.qualname, ...}} over the algorithm and loop packages."""
    out: dict = {}
    for pkg in packages():
        for f in sorted((SRC / pkg / pkg).rglob("*.py")):
            if f == Path(__file__).resolve():
                continue                                  # this generator's own examples
            mod = ".".join(f.relative_to(SRC / pkg).with_suffix("").parts)
            mod = mod[:-len(".__init__")] if mod.endswith(".__init__") else mod
            for ref, names in _citations(f, mod).items():
                out.setdefault(ref, set()).update(names)
    return out


def equations_md() -> str:
    m = equation_map()
    L = ["# Thesis equations in the code", "",
         "Generated by `./ehs docs` from the docstrings, comments and parameter docs that cite an equation "
         "(a test fails when this file is stale).  Each row is an equation of the thesis and the functions or "
         "classes whose text cites it: where it is implemented, or where a reading of it is documented "
         "(docs/interpretations.md gives every reading).  A module name alone means its module docstring "
         "states the equation.  Equations of the thesis that are not in this table are analysis - error "
         "dynamics, Lyapunov functions and stability proofs - or intermediate steps of a derivation.", ""]
    chapters = {2: "2 - modelling", 3: "3 - DOB-based backstepping (valve)", 4: "4 - dual ESMO (valve)",
                5: "5 - NN-DOB sliding mode (valve, Stribeck friction)", 6: "6 - ESMO and DSC (pump EHA)",
                7: "7 - output feedback, DESO-OFRC (pump EHA)", 8: "8"}
    for ch in sorted({c for c, _ in m}):
        L += [f"## Chapter {chapters.get(ch, ch)}", "", "| equation | implemented or read in | parameters |",
              "|---|---|---|"]
        for c, n in sorted(k for k in m if k[0] == ch):
            names = sorted(m[(c, n)])
            params = [q for q in names if q.endswith("Params")]
            code = [q for q in names if q not in params]
            L.append(f"| ({c}.{n}) | {', '.join(f'`{q}`' for q in code)} | {', '.join(f'`{q}`' for q in params)} |")
        L.append("")
    return "\n".join(L).rstrip() + "\n"


# ------------------------------------------------------------------ usage.md's catalogue
def _first_line(cls) -> str:
    """The first paragraph of the class's own docstring, else of its module's."""
    import inspect
    doc = cls.__dict__.get("__doc__") or sys.modules[cls.__module__].__doc__ or ""
    return " ".join(inspect.cleandoc(doc).split("\n\n")[0].split()).replace("|", "\\|")


def catalogue_section() -> str:
    """The installed plug-ins and the shipped experiments (docs/usage.md)."""
    from ehs_core.registry import CONTROLLERS, OBSERVERS, PLANTS
    from ehs_core.yamlio import safe_load
    L = ["<!-- catalogue:begin (generated by ./ehs docs; do not edit) -->", ""]
    for title, reg in (("Plant models", PLANTS), ("Observers", OBSERVERS), ("Controllers", CONTROLLERS)):
        L += [f"**{title}** (`{reg.path}`):", "", "| name | class | what |", "|---|---|---|"]
        for name, cls in reg.all().items():
            L.append(f"| `{name}` | `{cls.__module__}.{cls.__qualname__}` | {_first_line(cls)} |")
        L.append("")
    L += ["**Experiments** (config/experiments):", "", "| file | comparison | runs |", "|---|---|---|"]
    for f in sorted((ROOT / "config" / "experiments").glob("*.yaml")):
        ex = (safe_load(f.read_text()) or {}).get("experiment", {})
        runs = ", ".join(str(r.get("label")) for r in ex.get("runs", []))
        L.append(f"| `{f.name}` | {ex.get('title', '')} | {runs} |")
    L += ["", "<!-- catalogue:end -->"]
    return "\n".join(L)


# ------------------------------------------------------------------------------ the command
def _with_section(path: Path, name: str, section: str, heading: str) -> str:
    """``path``'s text with the generated section between its ``name`` markers replaced."""
    text = path.read_text() if path.exists() else ""
    begin, end = f"<!-- {name}:begin", f"<!-- {name}:end -->"
    if begin in text and end in text:
        return text[:text.index(begin)] + section + text[text.index(end) + len(end):]
    return text.rstrip() + f"\n\n## {heading}\n\n" + section + "\n"


RECORD_QOS_HEAD = """\
# Generated by ./ehs docs (ehs_tools/docs.py: record_qos_yaml) - do not edit.
# QoS of the stock recorder's subscriptions to the per-sample topics (ehs_ros.topics.PER_SAMPLE, and
# ehs/estimate/<observer> for every registered observer):
#
#   ros2 bag record -a -s mcap --qos-profile-overrides-path config/rosbag2/record_qos.yaml
#
# Without it rosbag2 subscribes with history KEEP_LAST 10 (its default), and a recorder whose thread falls
# 10 samples behind the writers loses samples, even when the plant waits for it (wait_for_recorders:=1).
# Reliable and volatile, as the writers offer; as deep as the writers keep (ehs_ros.topics.RECORD_DEPTH).
# lockstep.launch.py record:=ros2bag passes this file.  A shadow observer with a label of your own
# (ehs/estimate/<label>) needs an entry of its own in a copy of this file.
"""


def record_qos_yaml() -> str:
    """config/rosbag2/record_qos.yaml: rosbag2's --qos-profile-overrides-path for every per-sample topic."""
    from ehs_core.registry import OBSERVERS
    from ehs_ros import topics
    names = [t for t in topics.PER_SAMPLE if t != topics.ESTIMATE]
    names += [f"{topics.ESTIMATE}/{o}" for o in sorted(OBSERVERS.names()) if o != "none"]
    body = "".join(f"/{t}:\n  history: keep_last\n  depth: {topics.RECORD_DEPTH}\n  reliability: reliable\n"
                   f"  durability: volatile\n" for t in names)
    return RECORD_QOS_HEAD + body


def generated() -> dict[Path, str]:
    """{file: its full generated text}."""
    from .layouts import files as layout_files
    arch, usage = DOCS / "architecture.md", DOCS / "usage.md"
    out = {DOCS / "parameters.md": parameters_md(), DOCS / "equations.md": equations_md(),
           arch: _with_section(arch, "deps", dependency_section(), "Package dependencies"),
           usage: _with_section(usage, "catalogue", catalogue_section(), "What is installed")}
    out.update({ROOT / rel: text for rel, text in layout_files().items()})      # PlotJuggler, Foxglove
    out[ROOT / "config" / "rosbag2" / "record_qos.yaml"] = record_qos_yaml()
    return out


def stale() -> list[Path]:
    return [p for p, text in generated().items() if not p.exists() or p.read_text() != text]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs docs", description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a generated file is stale, write nothing")
    a = ap.parse_args(argv)
    if a.check:
        bad = stale()
        for p in bad:
            print(f"ehs docs: {p.relative_to(ROOT)} is stale: run ./ehs docs", file=sys.stderr)
        return 1 if bad else 0
    for p, text in generated().items():
        if not p.exists() or p.read_text() != text:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
            print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
