"""Extended state observers: the single ESO (3.37)/(4.38) and the dual ESOs (3.38)/(4.36)-(4.37).

Single ESO (position only; SESO-BC, ESOBC of Ch. 3), x4 = d2:

    x1h' = x2h + 4 w e                      e = x1 - x1h
    x2h' = x3h + f1(x2h) + 6 w^2 e
    x3h' = f2(x2h, x3h) + g2(x3h, u) u + x4h + 4 w^3 e
    x4h' = w^4 e                                                          (4.38)

Dual ESOs (position and pressures; DESO-BC, 2-ESOBC):

    x1h' = x2h + 3 w1 e1                    e1 = x1 - x1h
    x2h' = x3 + f1(x2h) + xe1h + 3 w1^2 e1
    xe1h' = w1^3 e1                                                       (4.36)
    x3h' = f2(x2h, x3) + g2(x3, u) u + xe2h + 2 w2 e3    e3 = x3 - x3h
    xe2h' = w2^2 e3                                                       (4.37)

(3.38) prints x1h' = x2 + ...; x2 is not measured, (4.36) has x2h (interpretation B-2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_core.interfaces import OdeObserver, OdeParams
from ehs_core.params import pfield
from ehs_core.signals import Estimate


@dataclass(frozen=True)
class ESOParams(OdeParams):
    omega: float = pfield(450.0, doc="observer bandwidth omega_0 (H = [4w, 6w^2, 4w^3, w^4])", unit="rad/s",
                          lo=0.0, lo_open=True)


class SingleESO(OdeObserver):
    Params = ESOParams
    name = "eso"
    uses_pressures = False
    names = ("x1", "x2", "x3", "xe2")

    def initial(self, y1, y3):
        return (y1, 0.0, 0.0, 0.0)

    def rhs(self, z, y1, y3, u):
        m, w = self.model, self.p.omega
        x1, x2, x3, x4 = z
        e = y1 - x1
        return (x2 + 4 * w * e,
                x3 + m.f_mech(x1, x2) + 6 * w * w * e,
                m.f_press(x1, x2, x3) + m.g_in(x1, x3, u) * u + x4 + 4 * w ** 3 * e,
                w ** 4 * e)

    def output(self, z, y1, y3, u):
        r = self.rhs(z, y1, y3, u)
        return Estimate(observer=self.name, states=tuple(z), state_names=self.names, rates=r,
                        d1=math.nan, d2=z[3])


@dataclass(frozen=True)
class DESOParams(OdeParams):
    omega1: float = pfield(450.0, doc="bandwidth of the mechanical ESO (4.36)", unit="rad/s", lo=0.0, lo_open=True)
    omega2: float = pfield(450.0, doc="bandwidth of the pressure ESO (4.37)", unit="rad/s", lo=0.0, lo_open=True)


class DualESO(OdeObserver):
    Params = DESOParams
    name = "deso"
    names = ("x1", "x2", "xe1", "x3", "xe2")

    def corrections(self, e1: float, e3: float) -> tuple:
        """Output-error injection of (4.36)-(4.37): linear in e1 and e3."""
        w1, w2 = self.p.omega1, self.p.omega2
        return (3 * w1 * e1, 3 * w1 * w1 * e1, w1 ** 3 * e1), (2 * w2 * e3, w2 * w2 * e3)

    def initial(self, y1, y3):
        return (y1, 0.0, 0.0, y3, 0.0)

    def rhs(self, z, y1, y3, u):
        m = self.model
        x1, x2, xe1, x3, xe2 = z
        (c1, c2, c3), (c4, c5) = self.corrections(y1 - x1, y3 - x3)
        return (x2 + c1,
                y3 + m.f_mech(y1, x2) + xe1 + c2,
                c3,
                m.f_press(y1, x2, y3) + m.g_in(y1, y3, u) * u + xe2 + c4,
                c5)

    def extras(self, z, y1, y3) -> tuple:
        return (("x3_hat", z[3]),)

    def output(self, z, y1, y3, u):
        r = self.rhs(z, y1, y3, u)
        # report x3 as the measurement (what the controller uses); x3_hat is kept in extras
        return Estimate(observer=self.name, states=(z[0], z[1], z[2], y3, z[4]), state_names=self.names,
                        rates=r, d1=z[2], d2=z[4], d1_rate=r[2], extras=self.extras(z, y1, y3))
