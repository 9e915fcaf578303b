"""Common shape of every observer: ``step(measurement, u, dt) -> Estimate``.

Each observer is a continuous-time ODE, written once as

    z' = rhs(z, y1, y3, u)          estimate = output(z, y1, y3, u)

with y1 the measured angle and y3 = D (P1 - P2) / J the measured pressure term
(NaN where pressures are not used).  ``step`` is the sampled semantics: it
integrates the ODE with RK4 over the sample that ends at the measurement, with
the command ``u`` held there (zero-order hold) and the measured signals
interpolated linearly from the previous sample to this one.  The continuous
semantics integrates the same ``rhs`` together with the plant.

The first sample initialises the state from the measurement (``initial``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehs_core.integrators import rk4, rk4_array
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


class OdeObserver(Observer):
    """An observer given by ``initial``, ``rhs`` and ``output``."""

    uses_pressures = True

    def reset(self) -> None:
        self.z = None
        self.y_prev = None

    def signals(self, m: Measurement) -> tuple[float, float]:
        y3 = self.model.x3_from_pressures(m.p1, m.p2) if self.uses_pressures else math.nan
        return m.angle, y3

    def initial(self, y1: float, y3: float) -> tuple:
        raise NotImplementedError

    def rhs(self, z: tuple, y1: float, y3: float, u: float) -> tuple:
        raise NotImplementedError

    def output(self, z: tuple, y1: float, y3: float, u: float) -> Estimate:
        raise NotImplementedError

    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        y1, y3 = self.signals(m)
        if self.z is None:
            z0 = self.initial(y1, y3)
            self.z = z0 if isinstance(z0, np.ndarray) else tuple(z0)
        else:
            a1, a3 = self.y_prev
            b1, b3 = (y1 - a1) / dt, (y3 - a3) / dt
            rhs = self.rhs
            integrate = rk4_array if isinstance(self.z, np.ndarray) else rk4   # vector states (Ch. 5 NN weights)
            self.z = integrate(lambda tau, z: rhs(z, a1 + b1 * tau, a3 + b3 * tau, u), 0.0, self.z, dt,
                               self.p.substeps)
        self.y_prev = (y1, y3)
        return self.output(self.z, y1, y3, u)


@dataclass(frozen=True)
class NoParams:
    """This observer has no parameters."""


class NullObserver(Observer):
    """No observer: for controllers that use only the measurement (PID, PIDVFF)."""
    Params = NoParams
    name = "none"

    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        return Estimate(observer="none")


def sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
