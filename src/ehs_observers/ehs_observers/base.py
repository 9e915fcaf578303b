"""Common shape of every observer: ``step(measurement, u, dt) -> Estimate``.

``u`` is the command that was held over the interval that ends at the
measurement's stamp (zero-order hold); ``dt`` is that interval's length.
"""
from __future__ import annotations

from dataclasses import dataclass

from ehs_core.signals import Estimate, Measurement


class Observer:
    Params: type = type(None)
    name: str = "observer"

    def __init__(self, params, model):
        self.model = model
        self.p = params
        self.reset()

    def reset(self) -> None:
        pass

    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        raise NotImplementedError


@dataclass(frozen=True)
class NoParams:
    """This observer has no parameters."""


class NullObserver(Observer):
    """No observer: for controllers that use only the measurement (PID, PIDVFF)."""
    Params = NoParams
    name = "none"

    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        return Estimate(observer="none")
