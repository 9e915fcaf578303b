"""Observer-based backstepping of Ch. 3 and Ch. 4: (3.25)-(3.27) = (4.24)-(4.29).

    z1 = x1 - x1d
    alpha1 = x1d' - k1 z1                                                 (4.25)
    z2 = x2h - alpha1
    alpha2 = -f1(x2h) - d1h + alpha1' - k2 z2                             (4.27) = x3d of (3.26)
    z3 = x3 - alpha2
    u = (-f2(x2h, x3) - d2h + alpha2' - k3 z3) / g2(x3, u)                (4.29)

with the derivatives computed analytically from the observer's equations
(x2h' and d1h' are rates the observer reports):

    alpha1'  = x1d'' - k1 (x2h - x1d')
    alpha1'' = x1d''' - k1 (x2h' - x1d'')
    alpha2'  = -f1'(x2h) x2h' - d1h' + alpha1'' - k2 (x2h' - alpha1')

(3.27) prints "- x3d'"; the error dynamics (3.28) need "+ x3d'", as (4.29) has
(interpretation B-1).  g2 depends on sign(u): since g2 > 0, sign(u) is the sign of
the numerator, so u is explicit.

Which observer feeds it makes the thesis's controllers:
DOB-BC (Ch. 3 proposed) = dob, 2-ESOBC / DESO-BC = deso, UDEBC = ude,
DESMO-BC = desmo, ESOBC / SESO-BC = eso with ``x3_source: estimate`` (no
pressure sensors, d1 not estimated: d1h = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_core.interfaces import Controller
from ehs_core.params import ParamSet, pfield
from ehs_core.signals import Command, Estimate, Measurement, Reference



@dataclass(frozen=True)
class BacksteppingParams(ParamSet):
    k1: float = pfield(450.0, doc="position gain k1", unit="1/s", lo=0.0, lo_open=True, hi=1.0e6)
    k2: float = pfield(350.0, doc="velocity gain k2", unit="1/s", lo=0.0, lo_open=True, hi=1.0e6)
    k3: float = pfield(100.0, doc="pressure gain k3", unit="1/s", lo=0.0, lo_open=True, hi=1.0e6)
    x3_source: str = pfield("measured", doc="x3 from the pressure sensors or from the observer",
                            choices=("measured", "estimate"), runtime=False)


class Backstepping(Controller):
    Params = BacksteppingParams
    name = "backstepping"
    _names = ("alpha1", "alpha2", "alpha2_dot", "z1", "z2", "z3")
    continuous_form = "static"      # a pure function of its inputs: usable at every RK4 stage

    @property
    def uses_pressures(self):
        return self.p.x3_source == "measured"

    def step(self, ref: Reference, m: Measurement, est: Estimate, dt: float) -> Command:
        p, mod = self.p, self.model
        x1 = m.angle
        x2h, dx2h = est.state("x2"), est.rate("x2")
        if p.x3_source == "measured":
            x3 = mod.x3_from_pressures(m.p1, m.p2)
        else:
            x3 = est.state("x3")
        d1h = 0.0 if math.isnan(est.d1) else est.d1
        dd1h = 0.0 if math.isnan(est.d1_rate) else est.d1_rate
        d2h = 0.0 if math.isnan(est.d2) else est.d2
        z1 = x1 - ref.r
        a1 = ref.r_d - p.k1 * z1
        da1 = ref.r_dd - p.k1 * (x2h - ref.r_d)
        dda1 = ref.r_ddd - p.k1 * (dx2h - ref.r_dd)
        z2 = x2h - a1
        a2 = -mod.f_mech(x1, x2h) - d1h + da1 - p.k2 * z2
        da2 = -mod.df_mech(x1, x2h) * dx2h - dd1h + dda1 - p.k2 * (dx2h - da1)
        z3 = x3 - a2
        num = -mod.f_press(x1, x2h, x3) - d2h + da2 - p.k3 * z3
        g = mod.g_in(x1, x3, num)
        u_raw = num / g if g > 0.0 else math.nan
        u, sat = self.limits.clip(u_raw) if math.isfinite(u_raw) else (u_raw, False)
        # no input gain (interpretation V-5): the stack outputs the safe value; the reason says why
        why = "" if g > 0.0 else (f"g2 = 0: the load pressure x3 = {x3:.4g} ({p.x3_source}) reaches the supply "
                                  f"pressure in the command's direction (outside Assumption 2-1)")
        return Command(u=u, u_raw=u_raw, saturated=sat, e1=z1, virtual_names=self._names,
                       virtual=(a1, a2, da2, z1, z2, z3), reason=why)
