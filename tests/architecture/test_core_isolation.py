"""ehs_core is ROS-free, and the algorithm modules import only ehs_core, numpy and the stdlib."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "src"
STDLIB_OK = {"__future__", "math", "dataclasses", "typing", "functools", "difflib", "importlib", "os",
             "pathlib", "random", "re", "collections", "itertools", "json", "time", "statistics", "enum"}


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module.split(".")[0], node.lineno


def test_ehs_core_never_imports_ros():
    bad = []
    for f in (ROOT / "ehs_core").rglob("*.py"):
        for mod, line in _imports(f):
            if mod in ("rclpy", "ehs_msgs", "ehs_ros", "std_msgs", "sensor_msgs", "rosidl_runtime_py") \
                    or mod.endswith("_msgs"):
                bad.append(f"{f.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_algorithm_modules_import_only_core_numpy_stdlib():
    bad = []
    for pkg in ("ehs_controllers", "ehs_observers"):
        for f in (ROOT / pkg / pkg).glob("*.py"):
            if f.name.endswith("_node.py"):
                continue
            for mod, line in _imports(f):
                if mod not in STDLIB_OK | {"ehs_core", "numpy", pkg}:
                    bad.append(f"{f.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_isolation_check_can_fail(tmp_path):
    """The scanner sees an rclpy import when there is one."""
    f = tmp_path / "x.py"
    f.write_text("import math\nfrom rclpy.node import Node\n")
    assert ("rclpy", 2) in list(_imports(f))
