"""Validated, frozen parameter sets and their strict YAML/dict loader.

Every tunable number in the project lives in a frozen dataclass whose fields are
declared with :func:`pfield`.  A field carries its documentation, unit and
admissible range in ``dataclasses.field(metadata=...)``; the same metadata is used

* by :func:`check_ranges` (called from each class's ``__post_init__``) to reject
  bad values before anything runs,
* by :func:`from_mapping` to load a YAML mapping strictly (unknown keys, missing
  keys and wrong types are errors naming the offending parameter), and
* by :func:`specs` to declare ROS parameters with descriptors and ranges (the ROS
  side lives in ``ehs_ros``; this module never imports rclpy).

Errors are :class:`ConfigError`, a ``ValueError`` whose ``path`` names the
parameter with its full dotted prefix, e.g. ``plant.params.J``.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from dataclasses import MISSING, dataclass
from typing import Any, Mapping

__all__ = [
    "ConfigError", "ParamSet", "pfield", "check_ranges", "from_mapping", "to_mapping",
    "ParamSpec", "specs", "unflatten",
]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""

    def __init__(self, path: str, message: str):
        self.path = path
        self.message = message
        super().__init__(f"parameter '{path}': {message}" if path else message)


def pfield(default: Any = MISSING, *, doc: str, unit: str = "", lo: float | None = None,
           hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
           choices: tuple | None = None, runtime: bool = True):
    """A dataclass field with documentation, unit and admissible range.

    ``lo``/``hi`` are inclusive bounds unless ``lo_open``/``hi_open``.  ``choices``
    restricts a string field.  ``runtime`` says whether the value may be changed
    while running (gains: yes; structural choices: no).
    """
    meta = dict(doc=doc, unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                choices=choices, runtime=runtime)
    if default is MISSING:
        return dataclasses.field(metadata=meta)
    if isinstance(default, (list, dict, set)):
        raise TypeError("use a tuple for sequence defaults")
    return dataclasses.field(default=default, metadata=meta)


class ParamSet:
    """Base of every parameter set: ``@dataclass(frozen=True) class XParams(ParamSet)``.

    Construction checks every field against its :func:`pfield` range (:func:`check_ranges`)
    and then calls :meth:`validate` for the relations between fields, so no set can exist
    with an out-of-range value, however it was built (YAML, ``ros2 param set``, code).
    """

    def __post_init__(self):
        check_ranges(self)
        self.validate()

    def validate(self) -> None:
        """Relations between fields (raise :class:`ConfigError` naming the field); none by default."""


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _range_text(m: Mapping) -> str:
    lo, hi = m.get("lo"), m.get("hi")
    left = "(" if m.get("lo_open") or lo is None else "["
    right = ")" if m.get("hi_open") or hi is None else "]"
    return f"{left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}{right}"


def check_ranges(obj, prefix: str = "") -> None:
    """Check every numeric field of ``obj``: finite, and inside its declared range.

    Raises :class:`ConfigError` naming the field.  Called from ``__post_init__``.
    """
    for f in dataclasses.fields(obj):
        m = f.metadata
        v = getattr(obj, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            continue  # nested sets validate themselves
        if m.get("choices") is not None and v not in m["choices"]:
            raise ConfigError(path, f"must be one of {', '.join(map(str, m['choices']))}; got {v!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            if isinstance(v, tuple):
                for i, item in enumerate(v):
                    if isinstance(item, float) and not math.isfinite(item):
                        raise ConfigError(f"{path}[{i}]", f"must be finite, got {item!r}")
            continue
        if isinstance(v, float) and math.isnan(v):
            raise ConfigError(path, "must be a number, got NaN")
        if isinstance(v, float) and math.isinf(v):
            # no parameter of a hydraulic bench is infinite: an infinite gain, limit or timeout is a typo
            unit = f" {m['unit']}" if m.get("unit") else ""
            raise ConfigError(path, f"must be finite{f' and in {_range_text(m)}{unit}' if lo_hi(m) else ''}; "
                                    f"got {v!r}")
        lo, hi = m.get("lo"), m.get("hi")
        bad = False
        if lo is not None and (v < lo or (m.get("lo_open") and v == lo)):
            bad = True
        if hi is not None and (v > hi or (m.get("hi_open") and v == hi)):
            bad = True
        if bad:
            unit = f" {m['unit']}" if m.get("unit") else ""
            raise ConfigError(path, f"must be in {_range_text(m)}{unit}; got {v!r}")


def lo_hi(m: Mapping) -> bool:
    return m.get("lo") is not None or m.get("hi") is not None


def _coerce(path: str, tp: Any, value: Any):
    """Convert a YAML scalar to the annotated field type, strictly."""
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"expected a number, got {type(value).__name__} {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(path, f"expected an integer, got {type(value).__name__} {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true/false, got {type(value).__name__} {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {type(value).__name__} {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"expected a list, got {type(value).__name__} {value!r}")
        item_t = args[0] if args else float
        return tuple(_coerce(f"{path}[{i}]", item_t, v) for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"expected a mapping, got {type(value).__name__} {value!r}")
        return from_mapping(tp, value, path)
    raise TypeError(f"unsupported field type {tp!r} at {path}")


def from_mapping(cls, data: Mapping | None, path: str = "", base: Any = None):
    """Build ``cls`` from a mapping, strictly.

    * a key that is not a field is an error, with the closest valid names;
    * a field without default that is absent (and not in ``base``) is an error;
    * values are type-checked and converted (YAML ``90`` is accepted for a float);
    * then ``cls.__post_init__`` validates ranges and relations.

    ``base`` is an instance whose values fill in absent keys (a named parameter set
    with per-field overrides on top).
    """
    data = {} if data is None else data
    prefix = f"{path}." if path else ""
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"expected a mapping, got {type(data).__name__}")
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; valid keys: {', '.join(names)}"
            raise ConfigError(f"{prefix}{key}", f"unknown parameter{hint}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        fpath = f"{prefix}{f.name}"
        if f.name in data:
            v = data[f.name]
            tp = hints[f.name]
            if dataclasses.is_dataclass(tp) and base is not None:
                kwargs[f.name] = from_mapping(tp, v, fpath, getattr(base, f.name))
            else:
                kwargs[f.name] = _coerce(fpath, tp, v)
        elif base is not None:
            kwargs[f.name] = getattr(base, f.name)
        elif f.default is MISSING and f.default_factory is MISSING:
            raise ConfigError(fpath, "missing (required, no default)")
    try:
        return cls(**kwargs)
    except ConfigError as e:
        if path and not e.path.startswith(prefix):
            raise ConfigError(f"{prefix}{e.path}", e.message) from None
        raise


def to_mapping(obj) -> dict:
    """The inverse of :func:`from_mapping` (tuples become lists)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_mapping(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


@dataclass(frozen=True)
class ParamSpec:
    """One flat parameter: what a ROS node declares for a dataclass field."""
    name: str
    type: type
    default: Any
    doc: str
    unit: str
    lo: float | None
    hi: float | None
    choices: tuple | None
    runtime: bool
    lo_open: bool = False
    hi_open: bool = False

    @property
    def range_text(self) -> str:
        """'(0, inf]', '[1, 1000]', or '' when unbounded."""
        if self.lo is None and self.hi is None:
            return ""
        return _range_text({"lo": self.lo, "hi": self.hi, "lo_open": self.lo_open, "hi_open": self.hi_open})


def specs(cls, prefix: str = "", instance: Any = None) -> list[ParamSpec]:
    """Flatten ``cls`` (recursively) into :class:`ParamSpec` rows.

    The default of each row is taken from ``instance`` when given, else from the
    field default (``MISSING`` when the field is required).
    """
    out: list[ParamSpec] = []
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        name = f"{prefix}{f.name}"
        if instance is not None:
            default = getattr(instance, f.name)
        else:
            default = f.default
        if dataclasses.is_dataclass(tp):
            sub = default if dataclasses.is_dataclass(default) else None
            out.extend(specs(tp, f"{name}.", sub))
            continue
        m = f.metadata
        out.append(ParamSpec(name, tp, default, m.get("doc", ""), m.get("unit", ""),
                             m.get("lo"), m.get("hi"), m.get("choices"), m.get("runtime", True),
                             m.get("lo_open", False), m.get("hi_open", False)))
    return out


def unflatten(flat: Mapping) -> dict:
    """``{'a.b': 1}`` -> ``{'a': {'b': 1}}``: ROS parameter names back to nested sections."""
    out: dict = {}
    for key, v in flat.items():
        parts = key.split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(key, "is both a value and a group")
        node[parts[-1]] = v
    return out
