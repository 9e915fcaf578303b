"""The PlotJuggler and Foxglove layouts (config/layouts, issue 17) are loaded as their tools read
them (XML, JSON), and every curve must name one of our topics and a numeric field of its message
type: a renamed field or topic breaks this test.  The files must also be what ehs_tools.layouts
generates (./ehs docs writes them)."""
from __future__ import annotations

import importlib
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAYOUTS = ROOT / "config" / "layouts"
NUMERIC = {"double", "float", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
           "boolean", "octet"}


def topic_types() -> dict:
    from ehs_record import bagio
    t = {"/" + bagio.rel(k): v for k, v in bagio.TOPICS.items()}
    t["/ehs/actuator_status"] = "ehs_msgs/msg/ActuatorStatus"
    return t


def msg_class(type_name: str):
    pkg, *_, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def resolve(topic: str, path: list) -> str:
    """The ROS type of ``path`` (field names) inside ``topic``'s message, or raise."""
    types = topic_types()
    if topic.startswith("/ehs/estimate/"):
        cls = msg_class("ehs_msgs/msg/StateEstimate")
    else:
        assert topic in types, f"{topic} is not one of our topics"
        cls = msg_class(types[topic])
    t = None
    for i, name in enumerate(path):
        fields = cls.get_fields_and_field_types()
        assert name in fields, f"{topic}: no field '{'/'.join(path[:i + 1])}' (fields: {sorted(fields)})"
        t = fields[name]
        if i < len(path) - 1:
            cls = msg_class(t.replace("/", "/msg/", 1) if "/msg/" not in t else t)
    return t


def curves_plotjuggler(path: Path) -> list:
    root = ET.parse(path).getroot()
    names = [c.get("name") for c in root.iter("curve")]
    topics = [t.get("name") for t in root.iter("topic")]
    assert names and topics
    out = []
    for n in names:
        topic = next((t for t in sorted(topics, key=len, reverse=True) if n.startswith(t + "/")), None)
        assert topic is not None, f"{path.name}: curve {n} is on no selected topic"
        out.append((topic, n[len(topic) + 1:].split("/")))
    return out


def curves_foxglove(path: Path) -> list:
    doc = json.loads(path.read_text())
    cfg = doc["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(doc["layout"])) == sorted(cfg), "every panel is in the layout tree, once"
    out = []
    for pid, c in cfg.items():
        if pid.startswith("Plot!"):
            for p in c["paths"]:
                topic, _, field = p["value"].partition(".")
                out.append((topic, field.split(".")))
        elif "topicPath" in c:
            resolve(c["topicPath"], [])
        elif "topicToRender" in c:
            assert c["topicToRender"] == "/diagnostics"
    return out


FILES = sorted(LAYOUTS.glob("*")) if LAYOUTS.is_dir() else []


def test_the_layouts_are_the_generated_ones():
    from ehs_tools.layouts import files
    want = files()
    assert sorted(str(p.relative_to(ROOT)) for p in FILES) == sorted(want)
    for rel, text in want.items():
        assert (ROOT / rel).read_text() == text, f"{rel} is stale: run ./ehs docs"


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_every_curve_of_a_layout_is_a_numeric_field_of_our_messages(path):
    curves = curves_plotjuggler(path) if path.suffix == ".xml" else curves_foxglove(path)
    assert len(curves) >= 10
    for topic, field in curves:
        assert resolve(topic, field) in NUMERIC, (path.name, topic, field)


def test_the_check_catches_a_renamed_field(tmp_path):
    """The negative control: a layout with a field that does not exist fails the resolution."""
    from ehs_tools.layouts import plotjuggler
    bad = tmp_path / "bad.xml"
    bad.write_text(plotjuggler("desmo").replace("/ehs/controller_state/tracking_error",
                                                "/ehs/controller_state/error"))
    with pytest.raises(AssertionError, match="no field 'error'"):
        for topic, field in curves_plotjuggler(bad):
            resolve(topic, field)
