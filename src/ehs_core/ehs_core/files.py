"""Named configuration files: where they are searched, and the named parameter sets.

A name such as ``plants/table_3_1.yaml`` or ``scenarios/ch4_slow_desmo_bc.yaml`` is looked up
in, in order: ``$EHS_CONFIG_DIR``, ``share/ehs_core/config`` of every prefix on
``AMENT_PREFIX_PATH`` (the installed copy) and the source checkout's ``config/``.  An existing
path is used as it is.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

from .params import ConfigError, from_mapping
from .registry import PLANTS
from .yamlio import YAMLError, safe_load


def config_dirs() -> list[Path]:
    """Where named configuration files are searched, in order."""
    dirs = []
    if os.environ.get("EHS_CONFIG_DIR"):
        dirs.append(Path(os.environ["EHS_CONFIG_DIR"]))
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        dirs.append(Path(prefix) / "share" / "ehs_core" / "config")
    dirs.append(Path(__file__).resolve().parents[3] / "config")   # source checkout
    return dirs


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except (OSError, ValueError):          # a name with a NUL byte, one too long for the file system
        return False


def find_config(rel: str) -> Path:
    if not isinstance(rel, (str, os.PathLike)) or not str(rel):
        raise ConfigError("", f"a file name; got {rel!r}")
    p = Path(rel)
    if p.is_absolute() or _exists(p):
        if _exists(p):
            return p
        raise ConfigError("", f"file not found: {rel}")
    for d in config_dirs():
        if _exists(d / rel):
            return d / rel
    raise ConfigError("", f"'{rel}' not found under any of: {', '.join(map(str, config_dirs()))}")


def load_yaml(path) -> Any:
    path = Path(path)
    if not path.exists():
        raise ConfigError("", f"file not found: {path}")
    try:
        with open(path) as f:
            return safe_load(f)
    except YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f" (line {where.line + 1}, column {where.column + 1})" if where is not None else ""
        what = getattr(e, "problem", None) or " ".join(str(e).split())
        raise ConfigError("", f"{path}: not valid YAML{at}: {what}") from None


def load_top_mapping(path, key: str, allowed) -> tuple[Path, dict]:
    """A config file whose one top-level key ``key`` holds a mapping with keys from ``allowed``
    (an experiment, a study): (its path, a copy of that mapping), or a ConfigError naming the key."""
    p = find_config(str(path))
    doc = load_yaml(p)
    if not isinstance(doc, Mapping) or not isinstance(doc.get(key), Mapping):
        raise ConfigError(key, f"{p}: needs a top-level '{key}:' mapping")
    sec = dict(doc[key])
    unknown = set(sec) - set(allowed)
    if unknown:
        raise ConfigError(f"{key}.{sorted(map(str, unknown))[0]}", f"unknown key; valid: {', '.join(sorted(allowed))}")
    return p, sec


def load_param_set(name: str, model: str, accept_unidentified: bool = False):
    """A named, validated parameter set (config/plants/<name>.yaml) of the plant model ``model``.  A set
    that ./ehs identify wrote as NOT IDENTIFIED (its ``identified.verdict``: a core parameter the bags
    could not identify) is refused unless ``accept_unidentified`` - the section's own flag next to its
    ``param_set`` (issue 30: such a set loaded like any other)."""
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ConfigError("param_set", f"a parameter set's name (config/plants/NAME.yaml); got {name!r}")
    path = find_config(f"plants/{name}.yaml")
    doc = load_yaml(path)
    if not isinstance(doc, Mapping) or "params" not in doc or "model" not in doc:
        raise ConfigError("", f"{path}: a parameter set needs 'model' and 'params'")
    if doc["model"] != model:
        raise ConfigError("param_set", f"set '{name}' is for model '{doc['model']}', not '{model}'")
    idf = doc.get("identified")
    if isinstance(idf, Mapping) and idf.get("verdict") == "NOT IDENTIFIED" and not accept_unidentified:
        missing = idf.get("core_not_identified") or {}
        why = "; ".join(f"{k}: {w}" for k, w in missing.items()) if isinstance(missing, Mapping) else str(missing)
        raise ConfigError("param_set", f"set '{name}' is NOT IDENTIFIED ({why or 'see its identified block'}): "
                                       f"set accept_unidentified: true beside param_set to use it anyway")
    return from_mapping(PLANTS.resolve(model).Params, doc["params"], f"{name}.params")


def param_set_names(model: str | None = None) -> list[str]:
    names = set()
    for d in config_dirs():
        for f in (d / "plants").glob("*.yaml"):
            try:
                doc = load_yaml(f)
            except ConfigError:
                continue
            if isinstance(doc, Mapping) and (model is None or doc.get("model") == model):
                names.add(f.stem)
    return sorted(names)
