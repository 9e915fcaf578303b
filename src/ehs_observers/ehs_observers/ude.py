"""Uncertainty and disturbance estimator (UDE) of Ch. 3, (3.39)-(3.40).

    d1_hat = q1 (x2h' - x3 - f1(x2h)),   d2_hat = q2 (x3' - g2(x3, u) u - f2(x2h, x3)),
    q_i = 1 / (T_i s + 1)

The derivatives are not computed: with d_hat = q (s y - v) and r = y/T - d_hat,
r' = (d_hat + v) / T, one state per channel.  The velocity x2h comes from Levant's
differentiator (3.1), which the thesis does not name for UDEBC (interpretation B-3).
"""
from __future__ import annotations

from dataclasses import dataclass

from ehs_core.interfaces import OdeParams
from ehs_core.params import pfield

from .levant import WithDifferentiator


@dataclass(frozen=True)
class UDEParams(OdeParams):
    T1: float = pfield(0.01, doc="time constant of the low-pass filter q1 (3.40)", unit="s", lo=0.0, lo_open=True)
    T2: float = pfield(0.01, doc="time constant of the low-pass filter q2 (3.40)", unit="s", lo=0.0, lo_open=True)
    levant_gains: tuple[float, ...] = pfield((5.0, 5.0, 10.0), doc="differentiator gains for x2_hat (3.1)")


class UDE(WithDifferentiator):
    Params = UDEParams
    name = "ude"

    def initial(self, y1, y3):
        return self.initial_with(y1, 0.0, y3 / self.p.T2)       # d1_hat = d2_hat = 0 at start

    def parts(self, z, y1, y3, u):
        m, p = self.model, self.p
        v, x2h, dx2h, (r1, r2) = self.split(z, y1)
        d1 = x2h / p.T1 - r1
        d2 = y3 / p.T2 - r2
        dr1 = (d1 + y3 + m.f_mech(y1, x2h)) / p.T1
        dr2 = (d2 + m.g_in(y1, y3, u) * u + m.f_press(y1, x2h, y3)) / p.T2
        return v, x2h, dx2h, d1, d2, (dr1, dr2), dx2h / p.T1 - dr1
