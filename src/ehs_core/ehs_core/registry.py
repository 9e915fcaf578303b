"""Registries of plug-ins: configuration names -> classes, read from Python entry points.

Every package that brings algorithms declares them in its ``setup.py``, the way a
ros2_control package exports its controllers to pluginlib::

    entry_points={
        "ehs.observers": ["luenberger = my_lab_observers.luenberger:Luenberger"],
        "ehs.controllers": [...],
        "ehs.plants": [...],
    }

and a scenario selects them by name (``observer.type: luenberger``).  The kernel reads the
entry points of whatever is installed and names no package itself, so a lab adds an observer
in its own package without touching this repository.  A class is checked against its declared
interface (:func:`ehs_core.interfaces.missing`) when it is first loaded; what it lacks is an
error naming the plug-in, its origin and every missing member.

An unknown name is an error listing the valid ones (with the closest matches).
"""
from __future__ import annotations

import difflib
from importlib import metadata

from .interfaces import missing
from .params import ConfigError

GROUPS = {"plant": "ehs.plants", "observer": "ehs.observers", "controller": "ehs.controllers"}


class UnknownNameError(ConfigError):
    pass


class PluginError(ConfigError):
    """An installed plug-in cannot be used: it does not load, or lacks a declared member."""


def _entry_points(group: str) -> list:
    eps = metadata.entry_points()
    if hasattr(eps, "select"):          # Python >= 3.10
        return list(eps.select(group=group))
    return list(eps.get(group, ()))     # Python 3.9 (PyPy 3.9 runs the offline batch)


def _origin(ep) -> str:
    dist = getattr(ep, "dist", None)
    name = getattr(dist, "name", None) or (dist.metadata["Name"] if dist is not None else None)
    return f"{ep.value} (package {name})" if name else ep.value


class Registry:
    """The plug-ins of one kind (``plant``, ``observer`` or ``controller``)."""

    def __init__(self, kind: str, path: str):
        self.kind = kind
        self.group = GROUPS[kind]
        self.path = path              # the config key that selects from this registry
        self._eps: dict | None = None
        self._cache: dict[str, type] = {}

    def _entries(self) -> dict:
        if self._eps is None:
            found: dict = {}
            for ep in _entry_points(self.group):
                prev = found.get(ep.name)
                if prev is not None and prev.value != ep.value:
                    raise PluginError(self.path, f"two {self.kind} plug-ins are named '{ep.name}': "
                                                 f"{_origin(prev)} and {_origin(ep)}")
                found[ep.name] = ep
            self._eps = found
        return self._eps

    def refresh(self) -> None:
        """Forget what was read (after installing a plug-in package in this process)."""
        self._eps = None
        self._cache.clear()

    def names(self) -> list[str]:
        return sorted(self._entries())

    def __contains__(self, name: str) -> bool:
        return isinstance(name, str) and name in self._entries()

    def origin(self, name: str) -> str:
        """Where the plug-in ``name`` comes from: ``module:attr (package dist)``."""
        self.check(name)
        return _origin(self._entries()[name])

    def check(self, name: str) -> None:
        if name not in self:                     # also a name that is no string (a list, a number)
            names = self.names()
            close = difflib.get_close_matches(str(name), names, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            have = ", ".join(names) if names else (f"none installed: no package declares entry points in "
                                                   f"'{self.group}' (is the workspace built and sourced?)")
            raise UnknownNameError(self.path, f"unknown {self.kind} '{name}'{hint}; valid: {have}")

    def resolve(self, name: str) -> type:
        """The class registered as ``name``, loaded and checked once."""
        self.check(name)
        if name not in self._cache:
            ep = self._entries()[name]
            try:
                cls = ep.load()
            except Exception as e:  # noqa: BLE001 - a broken plug-in is a configuration error here
                raise PluginError(self.path, f"{self.kind} plug-in '{name}' from {_origin(ep)} does not "
                                             f"load: {type(e).__name__}: {e}") from e
            lacks = missing(self.kind, cls)
            if lacks:
                raise PluginError(self.path, f"{self.kind} plug-in '{name}' from {_origin(ep)} does not "
                                             f"implement the {self.kind} interface: missing {', '.join(lacks)}")
            self._cache[name] = cls
        return self._cache[name]

    def all(self) -> dict:
        """Every registered class by name (each loaded and checked)."""
        return {n: self.resolve(n) for n in self.names()}


PLANTS = Registry("plant", "model.type")
OBSERVERS = Registry("observer", "observer.type")
CONTROLLERS = Registry("controller", "controller.type")
