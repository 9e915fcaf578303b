"""The launch files cannot run here (no ros2launch on PyPI): check what can be checked
statically - they parse, and every executable they start is a console script of its package."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def entry_points(pkg: str) -> set:
    text = (ROOT / "src" / pkg / "setup.py").read_text()
    return set(re.findall(r'"(\w+) = ', text))


def test_launch_files_start_existing_executables():
    files = sorted((ROOT / "src" / "ehs_bringup" / "launch").glob("*.launch.py"))
    assert files
    for f in files:
        tree = ast.parse(f.read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Node"]
        assert calls, f
        for c in calls:
            kw = {k.arg: k.value.value for k in c.keywords if isinstance(k.value, ast.Constant)}
            assert kw["executable"] in entry_points(kw["package"]), (f.name, kw)
