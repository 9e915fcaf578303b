"""Registries: config names -> classes.

Entries are ``"module:Class"`` strings resolved on first use, so ehs_core names the
algorithms of ehs_observers / ehs_controllers without importing them (and without
import-order side effects).  An unknown name is an error listing the valid ones.
"""
from __future__ import annotations

import difflib
import importlib

from .params import ConfigError


class UnknownNameError(ConfigError):
    pass


class Registry:
    def __init__(self, kind: str, entries: dict[str, str], path: str):
        self.kind = kind
        self.path = path          # the config key that selects from this registry
        self._entries = dict(entries)
        self._cache: dict[str, type] = {}

    def names(self) -> list[str]:
        return sorted(self._entries)

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def check(self, name: str) -> None:
        if name not in self._entries:
            close = difflib.get_close_matches(str(name), self.names(), n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise UnknownNameError(self.path, f"unknown {self.kind} '{name}'{hint}; valid: {', '.join(self.names())}")

    def resolve(self, name: str) -> type:
        self.check(name)
        if name not in self._cache:
            mod, _, attr = self._entries[name].partition(":")
            self._cache[name] = getattr(importlib.import_module(mod), attr)
        return self._cache[name]


PLANTS = Registry("plant model", {
    "valve": "ehs_core.models.valve:ValveModel",
    "eha": "ehs_core.models.eha:EHAModel",
}, "plant.model")

PLANT_PARAMS = {
    "valve": "ehs_core.models.valve:ValveParams",
    "eha": "ehs_core.models.eha:EHAParams",
}

CONTROLLERS = Registry("controller", {
    "pid": "ehs_controllers.pid:PID",
    "pidvff": "ehs_controllers.pid:PIDVFF",
    "backstepping": "ehs_controllers.backstepping:Backstepping",
    "openloop": "ehs_controllers.openloop:OpenLoop",
    "nn_smc": "ehs_controllers.nnsmc:NNSMC",
    "dsc": "ehs_controllers.dsc:DSC",
    "stw": "ehs_controllers.stw:SuperTwisting",
}, "controller.type")

OBSERVERS = Registry("observer", {
    "none": "ehs_observers.base:NullObserver",
    "levant": "ehs_observers.levant:Levant",
    "dob": "ehs_observers.dob:DualDOB",
    "eso": "ehs_observers.eso:SingleESO",
    "deso": "ehs_observers.eso:DualESO",
    "ude": "ehs_observers.ude:UDE",
    "desmo": "ehs_observers.esmo:DualESMO",
    "eso_dob": "ehs_observers.eso_dob:EsoDob",
    "nndob": "ehs_observers.nndob:NNDOB",
    "esmo": "ehs_observers.esmo6:ESMO6",
}, "observer.type")


def plant_params_class(model: str) -> type:
    PLANTS.check(model)
    mod, _, attr = PLANT_PARAMS[model].partition(":")
    return getattr(importlib.import_module(mod), attr)
