"""Every number of ./ehs reproduce is unchanged by the refactors: the JSON of each chapter and
semantics, byte for byte, against tests/data/reproduce_golden/ (written by the code before the
architecture change of issue 13, commit 46e9b52).

Chapters 3, 4, 6 and 7 run under PyPy where ./ehs setup made its venv (the same source, the same
bytes: tested in tests/runtime/test_batch.py), else on CPython; Ch. 5's numpy networks run on
CPython.  Ch. 5 in the continuous semantics takes ~17 minutes here: it is marked slow.

The sampled goldens pin the explicit sampled-data forms (``--variant explicit``: every observer's
``discretization`` at rk4), the implementation they were written with; the implicit-explicit forms
of issue 15 are the defaults now and are checked in tests/runtime/test_sampled.py."""
import subprocess
import sys
from pathlib import Path

import pytest

from ehs_tools import pypy

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "reproduce_golden"
CASES = [(ch, sem) for ch in ("ch3", "ch4", "ch5", "ch6", "ch7") for sem in ("sampled", "continuous")]


@pytest.mark.parametrize("chapter, semantics", [
    pytest.param(ch, sem, marks=[pytest.mark.slow] if (ch, sem) == ("ch5", "continuous") else [])
    for ch, sem in CASES])
def test_reproduce_json_is_unchanged(chapter, semantics):
    args = [sys.executable, "-m", "ehs_tools.cli", "reproduce", chapter, "--semantics", semantics, "--json"]
    if semantics == "sampled":
        args += ["--variant", "explicit"]
    if chapter != "ch5" and pypy.interpreter():
        args.append("--pypy")
    r = subprocess.run(args, capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout == (GOLDEN / f"{chapter}_{semantics}.json").read_text()
