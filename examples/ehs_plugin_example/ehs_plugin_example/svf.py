"""A linear state-variable filter (SVF) as an observer: the velocity and acceleration of the
measured angle from a critically damped second-order filter, no disturbance estimate.

    z1' = z2
    z2' = w^2 (y1 - z1) - 2 zeta w z2          x2_hat = z2,  x2_hat' = z2'

It is the linear differentiator every lab has used before Levant's: with backstepping and the
measured pressure term it is "backstepping without a disturbance observer", the baseline against
which the thesis's observers (DOB, ESO, ESMO) are judged.  d1 and d2 are not estimated (NaN:
the backstepping law takes them as zero).

Written as a plug-in: it subclasses the kernel's OdeObserver (sampled and continuous semantics
for free), declares its parameters with pfield, and is registered by the entry point in
pyproject.toml - nothing in the ehs_adrc repository names it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_core.interfaces import OdeObserver, OdeParams
from ehs_core.params import pfield
from ehs_core.signals import Estimate


@dataclass(frozen=True)
class SVFParams(OdeParams):
    omega: float = pfield(300.0, doc="filter bandwidth", unit="rad/s", lo=0.0, lo_open=True)
    zeta: float = pfield(1.0, doc="filter damping ratio (1: critically damped)", lo=0.0, lo_open=True)


class StateVariableFilter(OdeObserver):
    Params = SVFParams
    name = "svf"
    uses_pressures = True          # x3 is reported from the measured pressures
    names = ("x1", "x2", "x3")

    def initial(self, y1, y3):
        return (y1, 0.0)

    def rhs(self, z, y1, y3, u):
        w, zeta = self.p.omega, self.p.zeta
        return (z[1], w * w * (y1 - z[0]) - 2.0 * zeta * w * z[1])

    def output(self, z, y1, y3, u):
        r = self.rhs(z, y1, y3, u)
        return Estimate(observer=self.name, states=(y1, z[1], y3), state_names=self.names,
                        rates=(z[1], r[1], math.nan), d1=math.nan, d2=math.nan)
