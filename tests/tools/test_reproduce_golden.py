"""Every number of ./ehs reproduce is unchanged by the refactors: the JSON of each chapter and
semantics, byte for byte, against tests/data/reproduce_golden/ (written by the code before the
architecture change of issue 13, commit 46e9b52).

Chapters 3, 4, 6 and 7 run under PyPy where ./ehs setup made its venv (the same source, the same
bytes: tested in tests/runtime/test_batch.py), else on CPython; Ch. 5's numpy networks run on
CPython.  Ch. 5 in the continuous semantics takes ~17 minutes here: it is marked slow.

The sampled goldens pin the explicit sampled-data forms (``--variant explicit``: every observer's
``discretization`` at rk4), the implementation they were written with; the implicit-explicit forms
of issue 15 are the defaults now and are checked in tests/runtime/test_sampled.py.

Ch. 5 is compared to 3 % (structure, names and integers exactly): its RBF networks (51 nodes) go
through numpy's exp and OpenBLAS's dot, whose kernels are chosen per CPU (numpy's AVX-512 exp is not
libm's; OpenBLAS's Haswell, SkylakeX and Zen ddot kernels sum in different orders), and the adaptive
loop carries those last-bit differences to up to 1.2 % (sigma_e, M_e): on an AMD EPYC without AVX-512
the Ch. 5 fast M_e of NN-DOB SMC was 0.79943 deg, on the machine that wrote the golden 0.79019.  The
other chapters compute no reduction or transcendental through numpy and match byte for byte."""
import json
import math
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
    golden = (GOLDEN / f"{chapter}_{semantics}.json").read_text()
    if chapter != "ch5":
        assert r.stdout == golden
        return
    bad = _differences(json.loads(r.stdout), json.loads(golden), "", rel=0.03)
    assert not bad, "\n".join(bad[:20])


def _differences(a, b, where: str, rel: float) -> list:
    """Where ``a`` and ``b`` differ: structure, strings, ints and bools exactly; floats beyond ``rel``."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{where}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in _differences(a[k], b[k], f"{where}.{k}", rel)]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items vs {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{where}[{i}]", rel)]
    if isinstance(a, float) and isinstance(b, float):
        if a == b or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= rel * max(abs(a), abs(b), 1e-12)):
            return []
        return [f"{where}: {a!r} vs golden {b!r}"]
    return [] if (type(a) is type(b) and a == b) else [f"{where}: {a!r} vs golden {b!r}"]


def test_the_tolerant_comparison_can_fail():
    g = {"a": [1, {"m": 0.7947, "n": "x"}]}
    assert not _differences({"a": [1, {"m": 0.7921, "n": "x"}]}, g, "", 0.02)
    assert _differences({"a": [1, {"m": 0.70, "n": "x"}]}, g, "", 0.02)
    assert _differences({"a": [1, {"m": 0.7947, "n": "y"}]}, g, "", 0.02)
    assert _differences({"a": [2, {"m": 0.7947, "n": "x"}]}, g, "", 0.02)
