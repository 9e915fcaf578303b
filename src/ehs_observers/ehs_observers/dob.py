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

from ehs_core.params import pfield

from .levant import DifferentiatorParams, WithDifferentiator


@dataclass(frozen=True)
class DOBParams(DifferentiatorParams):
    l1: float = pfield(450.0, doc="gain of the mismatched-disturbance observer (3.6)", unit="1/s", lo=0.0, lo_open=True)
    l2: float = pfield(450.0, doc="gain of the matched-disturbance observer (3.16)", unit="1/s", lo=0.0, lo_open=True)


class DualDOB(WithDifferentiator):
    """The dual DOBs (3.6) and (3.16) on Levant's differentiator (3.1): DOB-BC, the proposed method of Ch. 3."""
    Params = DOBParams
    name = "dob"

    def initial_channels(self, y3):
        return (0.0, -self.p.l2 * y3)

    def channel(self, i, s, x, a, b):
        """d_hat = z + l x,  z' = -l d_hat - l (a + b)   ((3.6) for i = 1, (3.16) for i = 2)."""
        l = self.p.l1 if i == 1 else self.p.l2
        d = s + l * x
        return d, -l * d - l * (a + b)

    def d1_rate(self, ds1, dx2h):
        return ds1 + self.p.l1 * dx2h
