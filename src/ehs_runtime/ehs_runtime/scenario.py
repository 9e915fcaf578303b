"""Scenario files: one ROS 2 parameters file for every node of a run, and for offline runs.

A scenario file is a standard ROS 2 parameters file, so the same file works with
``ros2 run ... --ros-args --params-file``, ``ros2 launch`` and the offline runners::

    /**:                      # shared by every node
      ros__parameters:
        run:   {name, dt, duration, mode, semantics, window_t0, window_t1}
        model: {type, param_set, params: {...}}      # the NOMINAL model
    ehs_plant:
      ros__parameters:
        plant: {param_set, substeps, initial_angle, input_limit, params: {...}}   # the TRUE plant
        disturbance: {d1: {...}, d2: {...}, tau: {...}}
        sensors: {...}
        lockstep: {...}
    ehs_controller:
      ros__parameters:
        trajectory: {...}
        controller: {type, params: {...}}
        observer: {type, params: {...}}
        guard: {...}
        output: {limit, safe_value}

A node sees ``/**`` merged with its own section, as rcl does.  The schema of each section
is the kernel's (:mod:`ehs_core.schema`); this module knows only how a file is laid out.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

from ehs_core.files import find_config, load_yaml
from ehs_core.params import ConfigError
from ehs_core.schema import ControllerConfig, PlantConfig, controller_config, plant_config

PLANT_NODE = "ehs_plant"
CONTROLLER_NODE = "ehs_controller"
OBSERVER_NODE = "ehs_observer"
BRIDGE_NODE = "ehs_bridge"
SHARED = "/**"
# Parameters every rclpy node may carry that are not ours.
ROS_BUILTIN_PREFIXES = ("use_sim_time", "qos_overrides.", "start_type_description_service")


def node_parameters(doc: Any, node: str, source: str = "") -> dict:
    """The nested parameters a node sees in a ROS params file: '/**' merged with its own."""
    if not isinstance(doc, Mapping):
        raise ConfigError("", f"{source}: a parameters file is a mapping of node names")
    out: dict = {}
    for key in (SHARED, node, f"/{node}"):
        sec = doc.get(key)
        if sec is None:
            continue
        if not isinstance(sec, Mapping) or "ros__parameters" not in sec or \
                not isinstance(sec["ros__parameters"], (Mapping, type(None))):
            raise ConfigError(key, f"{source}: section '{key}' needs a 'ros__parameters' mapping")
        _deep_merge(out, sec["ros__parameters"] or {})
    return out


def _deep_merge(dst: dict, src: Mapping):
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _deep_merge(dst[k], v)
        elif isinstance(v, Mapping):
            dst[k] = {}
            _deep_merge(dst[k], v)
        else:
            dst[k] = v


def with_overlays(doc: Mapping, overlays: list, sources: list | None = None) -> dict:
    """``doc`` with each overlay's parameters on top, as a node reads several ``--params-file``s (a later
    file's parameter wins, parameter by parameter): a tuned overlay (./ehs tune) on its scenario."""
    out = copy.deepcopy(dict(doc))
    for i, ov in enumerate(overlays):
        src = sources[i] if sources else f"overlay {i}"
        if not isinstance(ov, Mapping) or not ov:
            raise ConfigError("overlay", f"{src}: an overlay is a parameters file (a mapping of node sections)")
        for key, sec in ov.items():
            if not isinstance(sec, Mapping) or not isinstance(sec.get("ros__parameters"), Mapping):
                raise ConfigError("overlay", f"{src}: section '{key}' needs a 'ros__parameters' mapping")
            dst = out.setdefault(key, {})
            if not isinstance(dst.get("ros__parameters"), dict):
                dst["ros__parameters"] = {}
            _deep_merge(dst["ros__parameters"], sec["ros__parameters"])
    return out


def apply_overlay_files(doc: Mapping, ov, where: str) -> dict:
    """``doc`` with the overlay file(s) ``ov`` (a config-relative name or a list of them) on top; a bad
    name or file is a ConfigError at ``where`` (an experiment's run, a study's case)."""
    files = ov if isinstance(ov, list) else [ov]
    if not files or not all(isinstance(f, str) and f for f in files):
        raise ConfigError(where, f"an overlay file name or a list of them; got {ov!r}")
    try:
        paths = [find_config(f) for f in files]
        return with_overlays(doc, [load_yaml(p) for p in paths], [str(p) for p in paths])
    except ConfigError as e:
        raise ConfigError(where, e.message) from None


def strip_ros_builtins(params: dict) -> dict:
    """A flat parameter dict without rclpy's own parameters (use_sim_time, qos_overrides, ...)."""
    return {k: v for k, v in params.items() if not k.startswith(ROS_BUILTIN_PREFIXES)}


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file: the configuration of each role."""
    path: str
    plant: PlantConfig
    controller: ControllerConfig


def load_scenario(path) -> Scenario:
    src = str(path)
    return scenario_from_doc(load_yaml(find_config(src)), src)


def scenario_from_doc(doc: Any, src: str = "<document>") -> Scenario:
    """A scenario from its parsed parameters file (``src`` names it in errors): what a study or a replay
    that edits a scenario in memory loads, without a file."""
    try:
        pc = plant_config(node_parameters(doc, PLANT_NODE, src))
        cc = controller_config(node_parameters(doc, CONTROLLER_NODE, src))
    except ConfigError as e:
        raise ConfigError(e.path, f"{e.message} (in {src})") from None
    if cc.run != pc.run:
        raise ConfigError("run", f"{src}: plant and controller see different run.* (put run under '/**')")
    return Scenario(src, pc, cc)


def shortened(scn: Scenario, duration: float) -> Scenario:
    """``scn`` cut to ``duration`` seconds, the metrics window its second half."""
    r = dataclasses.replace(scn.plant.run, duration=duration, window_t0=duration / 2, window_t1=duration)
    return Scenario(scn.path, dataclasses.replace(scn.plant, run=r), dataclasses.replace(scn.controller, run=r))
