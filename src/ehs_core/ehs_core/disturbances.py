"""Injected disturbance profiles.

The thesis injects lumped disturbances directly into (2.6):

* (3.45)-(3.46): d(t) = 0 for t < t_on, A sin(w (t - t_on)) afterwards;
* (4.39): d(t) = A sin(w t + phase);
* Ch4 fast and open-loop tests, (5.49): d(t) = A sin(w t).

One shape covers all: ``A sin(w (t - t_start) + phase)`` for ``t >= t_start``, else 0.
``d1`` is in rad/s^2 (added to x2'), ``d2`` in rad/s^3 (added to x3').  A third channel
``tau`` [N m] adds an external torque opposing positive rotation (both plants; V-8).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import ParamSet, pfield


@dataclass(frozen=True)
class SineParams(ParamSet):
    amplitude: float = pfield(0.0, doc="amplitude A (0 disables)", unit="channel unit")
    omega: float = pfield(0.0, doc="angular frequency w (at most 1e6 rad/s, far past any sampled loop's Nyquist "
                          "rate)", unit="rad/s", lo=0.0, hi=1.0e6)
    phase: float = pfield(0.0, doc="phase", unit="rad")
    t_start: float = pfield(0.0, doc="switch-on time; the sine's argument starts there (3.45)", unit="s", lo=0.0,
                            hi=86400.0)


@dataclass(frozen=True)
class DisturbanceParams(ParamSet):
    """``disturbance.*`` in a scenario."""
    d1: SineParams = pfield(SineParams(), doc="mismatched disturbance d1 [rad/s^2]")
    d2: SineParams = pfield(SineParams(), doc="matched disturbance d2 [rad/s^3]")
    tau: SineParams = pfield(SineParams(), doc="external torque [N m] opposing positive rotation (on the valve "
                             "plant: -tau/J on x2', V-8)")


def _zero(t: float) -> float:
    return 0.0


def DelayedSine(p: SineParams):
    """t -> A sin(w (t - t_start) + phase) for t >= t_start, else 0 (a plain closure: it is
    evaluated at every RK4 stage)."""
    A, w, ph, t0 = p.amplitude, p.omega, p.phase, p.t_start
    if A == 0.0:
        return _zero
    sin = math.sin
    if t0 == 0.0:
        return lambda t: A * sin(w * t + ph) if t >= 0.0 else 0.0
    return lambda t: A * sin(w * (t - t0) + ph) if t >= t0 else 0.0


class Disturbance:
    """Evaluates all channels at time t."""

    def __init__(self, p: DisturbanceParams):
        self.params = p
        self.d1 = DelayedSine(p.d1)
        self.d2 = DelayedSine(p.d2)
        self.tau = DelayedSine(p.tau)

    def __call__(self, t: float):
        return self.d1(t), self.d2(t), self.tau(t)
