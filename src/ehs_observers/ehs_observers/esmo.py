"""The dual extended sliding mode observers of Ch. 4, (4.3)-(4.4).

    x1h' = x2h + eta1 S(e1)                               e1 = x1 - x1h
    x2h' = x3 + f1(x2h) + xe1h + 2 w1 eta1 S(e1)
    xe1h' = w1^2 eta1 S(e1)                                              (4.3)
    x3h' = f2(x2h, x3) + g2(x3, u) u + xe2h + eta2 S(e3)  e3 = x3 - x3h
    xe2h' = 2 w2 eta2 S(e3)                                              (4.4)

with S the boundary-layer sign of Remark 4-3, S(e) = tanh(e / eps); eps -> 0 is
the discontinuous sign of (4.3)-(4.4).  The layer widths eps1 [rad] and eps2
[rad/s^2] are parameters; their values are not in the thesis.  eps1 = 1e-3 rad and
eps2 = 10 rad/s^2 keep the in-layer gains eta/eps (1e3 and 2e3 1/s) inside RK4's
stability region at 1 ms and reproduce Fig. 4-2 (docs/reproduction.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_core.params import check_ranges, pfield
from ehs_core.signals import Estimate

from .base import OdeObserver


@dataclass(frozen=True)
class DESMOParams:
    omega1: float = pfield(450.0, doc="bandwidth of the mechanical ESMO (4.3)", unit="rad/s", lo=0.0, lo_open=True)
    omega2: float = pfield(450.0, doc="bandwidth of the pressure ESMO (4.4)", unit="rad/s", lo=0.0, lo_open=True)
    eta1: float = pfield(1.0, doc="switching gain of (4.3)", unit="rad/s", lo=0.0, lo_open=True)
    eta2: float = pfield(2.0e4, doc="switching gain of (4.4)", unit="rad/s^3", lo=0.0, lo_open=True)
    eps1: float = pfield(1.0e-3, doc="boundary layer of tanh(e1/eps1) (Remark 4-3)", unit="rad", lo=0.0, lo_open=True)
    eps2: float = pfield(10.0, doc="boundary layer of tanh(e3/eps2) (Remark 4-3); inside it the gain is "
                         "eta2/eps2, which RK4 at step h keeps stable only if h eta2/eps2 < 2.78",
                         unit="rad/s^2", lo=0.0, lo_open=True)
    substeps: int = pfield(1, doc="RK4 sub-steps per sample", lo=1, hi=1000)

    def __post_init__(self):
        check_ranges(self)


class DualESMO(OdeObserver):
    Params = DESMOParams
    name = "desmo"
    names = ("x1", "x2", "xe1", "x3", "xe2")

    def initial(self, y1, y3):
        return (y1, 0.0, 0.0, y3, 0.0)

    def rhs(self, z, y1, y3, u):
        m, p = self.model, self.p
        x1, x2, xe1, x3, xe2 = z
        s1 = p.eta1 * math.tanh((y1 - x1) / p.eps1)
        s3 = p.eta2 * math.tanh((y3 - x3) / p.eps2)
        return (x2 + s1,
                y3 + m.f_mech(y1, x2) + xe1 + 2 * p.omega1 * s1,
                p.omega1 ** 2 * s1,
                m.f_press(y1, x2, y3) + m.g_in(y1, y3, u) * u + xe2 + s3,
                2 * p.omega2 * s3)

    def output(self, z, y1, y3, u):
        r = self.rhs(z, y1, y3, u)
        e1 = y1 - z[0]
        return Estimate(observer=self.name, states=(z[0], z[1], z[2], y3, z[4]), state_names=self.names,
                        rates=r, d1=z[2], d2=z[4], d1_rate=r[2],
                        extras=(("x3_hat", z[3]), ("sliding_e1", e1), ("sliding_e3", y3 - z[3])))
