"""The dual disturbance observers of Ch. 3 on Levant's differentiator.

    x2_hat = y_2 of the differentiator (3.1), (3.2)
    d1_hat = z1 + l1 x2_hat,  z1' = -l1 d1_hat - l1 (x3 + f1(x2_hat))            (3.6)
    d2_hat = z2 + l2 x3,      z2' = -l2 d2_hat - l2 (g2(x3, u) u + f2(x2_hat, x3))  (3.16)

(3.6) prints the first line as d1_hat' = z1 + l1 x2_hat; the error dynamics (3.7)
follow from d1_hat = z1 + l1 x2_hat, as (3.16) has it (interpretation B-4).
d1_hat' = z1' + l1 x2_hat' is what backstepping's analytic alpha_2' uses.
"""
from __future__ import annotations

from dataclasses import dataclass

from ehs_core.interfaces import OdeParams
from ehs_core.params import pfield

from .levant import WithDifferentiator


@dataclass(frozen=True)
class DOBParams(OdeParams):
    l1: float = pfield(450.0, doc="gain of the mismatched-disturbance observer (3.6)", unit="1/s", lo=0.0, lo_open=True)
    l2: float = pfield(450.0, doc="gain of the matched-disturbance observer (3.16)", unit="1/s", lo=0.0, lo_open=True)
    levant_gains: tuple[float, ...] = pfield((5.0, 5.0, 10.0), doc="lambda_1..3 of the differentiator (3.1)")


class DualDOB(WithDifferentiator):
    Params = DOBParams
    name = "dob"

    def initial(self, y1, y3):
        return self.initial_with(y1, 0.0, -self.p.l2 * y3)      # d1_hat = d2_hat = 0 at start

    def parts(self, z, y1, y3, u):
        m, p = self.model, self.p
        v, x2h, dx2h, (z1, z2) = self.split(z, y1)
        d1 = z1 + p.l1 * x2h
        d2 = z2 + p.l2 * y3
        dz1 = -p.l1 * d1 - p.l1 * (y3 + m.f_mech(y1, x2h))
        dz2 = -p.l2 * d2 - p.l2 * (m.g_in(y1, y3, u) * u + m.f_press(y1, x2h, y3))
        return v, x2h, dx2h, d1, d2, (dz1, dz2), dz1 + p.l1 * dx2h
