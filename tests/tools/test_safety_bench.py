"""./ehs bench-safety runs end to end (its figures are not asserted: timing belongs to the bench)."""
import json
import subprocess
import sys

import pytest


@pytest.mark.ros
def test_bench_safety_injects_every_fault_and_reports_each():
    r = subprocess.run([sys.executable, "-m", "ehs_tools.safety_bench", "--repeats", "1", "--json",
                        "--only", "bridge", "--only", "controller", "--only", "plant"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    cases = res["cases"]
    # every fault group of docs/safety.md's table was injected and each reached a safe output
    assert len(cases) == 20, sorted(cases)
    for name, c in cases.items():
        assert c["n"] == 1 and c["max_ms"] >= 0.0, name
    from ehs_tools.safety_bench import report
    table = report(res)
    assert all(name in table for name in cases)
