"""docs/performance.md's table is one run of ./ehs bench: the rendering of docs/data/bench.json."""
import json
from pathlib import Path

from ehs_tools.bench import report

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_the_performance_table_is_made_from_the_saved_bench_result():
    table = report(json.loads((DOCS / "data" / "bench.json").read_text()))
    assert table in (DOCS / "performance.md").read_text(), "run ./ehs bench --report docs/data/bench.json"


def test_the_report_marks_every_checked_target():
    res = json.loads((DOCS / "data" / "bench.json").read_text())
    table = report(res)
    marks = sum(cell.strip().split(" / ").count("meets") + cell.strip().split(" / ").count("**misses**")
                for cell in (row.split("|")[-2] for row in table.splitlines()[2:]))
    assert marks == len(res["checks"])            # one mark per check (some rows hold several, " / ")
