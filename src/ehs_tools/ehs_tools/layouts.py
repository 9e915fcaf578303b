"""Live-plot layouts for the tools bench users already have: PlotJuggler and Foxglove.

    ./ehs docs        (writes them with the reference docs; test_layouts checks they are current)

One description of the panels (``PANELS``: reference vs angle, tracking error, command, chamber
pressures, disturbance estimates vs ground truth) is written as

* a PlotJuggler layout (XML, ``File > Load layout``; its ROS 2 topic subscriber with header stamps,
  so a lockstep run is plotted on its own sample time): config/layouts/plotjuggler_<observer>.xml;
* a Foxglove layout (JSON, ``Layouts > Import from file``; Plot panels on the header stamps, the
  Diagnostics summary and the actuator status): config/layouts/foxglove_<observer>.json.

The estimate topic carries the observer's label (ehs/estimate/<label>), so there is one layout per
observer of the shipped scenarios.  Every curve is a topic and a field path of our messages; a field
that is renamed breaks tests/architecture/test_layouts.py, which resolves them against the message
definitions.
"""
from __future__ import annotations

import json
from xml.sax.saxutils import quoteattr

# the observers whose estimates the layouts show: the Ch. 4 demo, Ch. 3, Ch. 6 bench, Ch. 7, Ch. 5
OBSERVERS = ("desmo", "eso_dob", "esmo", "deso", "nndob")
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd")


def panels(observer: str) -> list:
    """(title, [(topic, field path, legend)]) of every plot; field paths separated by '/'."""
    est = f"/ehs/estimate/{observer}"
    return [
        ("reference vs angle [rad]", [("/ehs/controller_state", "reference", "x1d"),
                                      ("/ehs/sensor_state", "angle", "x1 measured"),
                                      ("/ehs/truth", "x1", "x1 true (sim)")]),
        ("tracking error [rad]", [("/ehs/controller_state", "tracking_error", "e1 = x1 - x1d")]),
        ("command [V or rad/s]", [("/ehs/command", "value", "u"),
                                  ("/ehs/controller_state", "command_raw", "u before saturation")]),
        ("chamber pressures [Pa]", [("/ehs/sensor_state", "p1", "P1"), ("/ehs/sensor_state", "p2", "P2")]),
        (f"d1: {observer} vs truth", [(est, "d1", f"d1 {observer}"), ("/ehs/truth", "d1", "d1 true (sim)")]),
        (f"d2: {observer} vs truth", [(est, "d2", f"d2 {observer}"), ("/ehs/truth", "d2", "d2 true (sim)")]),
    ]


def topics_of(observer: str) -> list:
    return sorted({t for _, curves in panels(observer) for t, _, _ in curves} |
                  {"/ehs/actuator_status", "/diagnostics"})


# --------------------------------------------------------------------------- PlotJuggler
def plotjuggler(observer: str) -> str:
    """A PlotJuggler 3 layout: one tab, the panels stacked; curve names are /topic/field."""
    ps = panels(observer)
    size = ";".join([f"{1 / len(ps):.3f}"] * len(ps))
    out = ["<?xml version='1.0' encoding='UTF-8'?>", "<root>",
           ' <tabbed_widget name="Main Window" parent="main_window">',
           f' <Tab containers="1" tab_name={quoteattr("ehs " + observer)}>', "  <Container>",
           f'   <DockSplitter orientation="-" count="{len(ps)}" sizes="{size}">']
    for title, curves in ps:
        out += [f"    <DockArea name={quoteattr(title)}>",
                '     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">',
                '      <range left="0" right="1" top="1" bottom="-1"/>', "      <limitY/>"]
        out += [f"      <curve name={quoteattr(f'{t}/{f}')} color=\"{COLORS[i % len(COLORS)]}\"/>"
                for i, (t, f, _) in enumerate(curves)]
        out += ["     </plot>", "    </DockArea>"]
    out += ["   </DockSplitter>", "  </Container>", " </Tab>", ' <currentTabIndex index="0"/>',
            " </tabbed_widget>", ' <use_relative_time_offset enabled="1"/>', " <Plugins>",
            ' <plugin ID="ROS2 Topic Subscriber">', '  <use_header_stamp value="true"/>',
            '  <discard_large_arrays value="true"/>', '  <max_array_size value="100"/>',
            "  <selected_topics>"]
    out += [f"   <topic name={quoteattr(t)}/>" for t in topics_of(observer)]
    out += ["  </selected_topics>", " </plugin>", " </Plugins>", " <previouslyLoadedData/>",
            " <customMathEquations/>", " <snippets/>", "</root>", ""]
    return "\n".join(out)


# --------------------------------------------------------------------------- Foxglove
def foxglove(observer: str) -> dict:
    """A Foxglove layout (its 'export layout' JSON): Plot panels on the messages' header stamps,
    the diagnostics summary and the actuator status; message paths are /topic.field."""
    config, ids = {}, []
    for i, (title, curves) in enumerate(panels(observer)):
        pid = f"Plot!ehs{i}"
        ids.append(pid)
        config[pid] = {"title": title, "paths": [
            {"value": f"{t}.{f.replace('/', '.')}", "enabled": True, "timestampMethod": "headerStamp",
             "label": label, "color": COLORS[j % len(COLORS)]} for j, (t, f, label) in enumerate(curves)],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}
    config["DiagnosticSummary!ehs"] = {"minLevel": 0, "pinnedIds": [], "hardwareIdFilter": "", "topicToRender":
                                       "/diagnostics", "sortByLevel": True}
    config["RawMessages!ehs"] = {"topicPath": "/ehs/actuator_status", "diffEnabled": False, "diffMethod":
                                 "custom", "diffTopicPath": "", "showFullMessageForDiff": False, "expansion": "all"}

    def split(items, direction):
        if len(items) == 1:
            return items[0]
        h = len(items) // 2
        return {"first": split(items[:h], direction), "second": split(items[h:], direction),
                "direction": direction, "splitPercentage": round(100 * h / len(items), 1)}
    plots = split(ids, "column")
    side = {"first": "DiagnosticSummary!ehs", "second": "RawMessages!ehs", "direction": "column",
            "splitPercentage": 60}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": {"first": plots, "second": side, "direction": "row", "splitPercentage": 72}}


def files() -> dict:
    """relative path -> text of every layout."""
    out = {}
    for obs in OBSERVERS:
        out[f"config/layouts/plotjuggler_{obs}.xml"] = plotjuggler(obs)
        out[f"config/layouts/foxglove_{obs}.json"] = json.dumps(foxglove(obs), indent=2) + "\n"
    return out
