"""config/diagnostics/ehs_analyzers.yaml (diagnostic_aggregator, for rqt_robot_monitor; issue 17):
every diagnostic status our nodes publish is grouped by exactly one analyzer.  The status names are
read from the nodes' source (each ``diag.status(f"{...}: <role>", ...)``), so a node that adds or
renames one without an analyzer breaks this test."""
from __future__ import annotations

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]


def analyzers() -> dict:
    doc = yaml.safe_load((ROOT / "config" / "diagnostics" / "ehs_analyzers.yaml").read_text())
    p = doc["analyzers"]["ros__parameters"]
    return {k: v for k, v in p.items() if isinstance(v, dict)}


def matches(a: dict, name: str) -> bool:
    """diagnostic_aggregator's GenericAnalyzer: a status is its when any of name / startswith /
    contains / regex matches (the ones it has)."""
    return (name in a.get("name", []) or any(name.startswith(s) for s in a.get("startswith", []))
            or any(s in name for s in a.get("contains", []))
            or any(re.search(r, name) for r in a.get("regex", [])))


def published_roles() -> set:
    roles = set()
    for f in (ROOT / "src").rglob("*.py"):
        roles |= set(re.findall(r'diag\.status\(f"\{[^}]+\}: (\w+)"', f.read_text()))
    return roles


def test_every_diagnostic_status_has_exactly_one_analyzer():
    roles = published_roles()
    assert roles >= {"plant", "bridge", "controller", "loop"}, roles
    an = analyzers()
    for a in an.values():
        assert a["type"] == "diagnostic_aggregator/GenericAnalyzer" and a["path"]
    for role in roles:
        name = f"ehs_node: {role}"
        hit = [k for k, a in an.items() if matches(a, name)]
        assert len(hit) == 1, (role, hit)
