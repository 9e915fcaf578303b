"""Common shape of every controller: ``step(reference, measurement, estimate, dt) -> Command``."""
from __future__ import annotations

from ehs_core.signals import Command, Estimate, Limits, Measurement, Reference


class Controller:
    """Base class.  Subclasses set ``Params`` (a frozen, validated dataclass) and ``name``.

    ``model`` is the nominal model (ValveModel or EHAModel) the design uses;
    ``limits`` are the output limits that anti-windup logic must know.
    """

    Params: type = type(None)
    name: str = "controller"
    uses_pressures: bool = True

    def __init__(self, params, model, limits: Limits):
        self.model = model
        self.limits = limits
        self.set_params(params)
        self.reset()

    def set_params(self, params) -> None:
        if not isinstance(params, self.Params):
            raise TypeError(f"{self.name}: expected {self.Params.__name__}, got {type(params).__name__}")
        self.p = params

    def reset(self) -> None:
        pass

    def step(self, ref: Reference, m: Measurement, est: Estimate, dt: float) -> Command:
        raise NotImplementedError
