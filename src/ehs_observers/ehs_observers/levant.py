"""Levant's arbitrary-order robust exact differentiator (3.1), (5.15), (5.16).

For order n (n + 1 states z_0 ... z_n) differentiating f:

    v_0 = -l_0 |z_0 - f|^(n/(n+1)) sign(z_0 - f) + z_1
    v_i = -l_i |z_i - v_(i-1)|^((n-i)/(n+1-i)) sign(z_i - v_(i-1)) + z_(i+1)
    v_n = -l_n sign(z_n - v_(n-1))
    z_i' = v_i

n = 2 with (l_0, l_1, l_2) = (lambda_1, lambda_2, lambda_3) is (3.1); n = 3 with
(varsigma_1..4) is (5.15); n = 2 with (xi_1..3) on the pressure term is (5.16).
The gains include the Lipschitz constant L (the thesis's form).  (3.1)'s last line
prints |y3 - v2| sign(y3 - v2); the differentiator's last line is a pure sign, as
in (5.15)/(5.16) (interpretation B-5).

``discretization: imex`` steps it by backward Euler with the set-valued sign
(LevantCore.implicit_step; Mojallizadeh, Brogliato and Acary 2021; docs/sampled.md).
"""
from __future__ import annotations

from dataclasses import dataclass

from ehs_core.interfaces import OdeObserver, OdeParams
from ehs_core.params import ConfigError, pfield
from ehs_core.signals import Estimate


def sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@dataclass(frozen=True)
class LevantParams(OdeParams):
    gains: tuple[float, ...] = pfield((5.0, 5.0, 10.0), doc="lambda_0..lambda_n (n + 1 gains: order n); "
                                      "(3.1): 5, 5, 10")

    def validate(self):
        if len(self.gains) < 2:
            raise ConfigError("gains", "needs at least 2 gains (a first-order differentiator)")
        if any(g <= 0 for g in self.gains):
            raise ConfigError("gains", f"must all be > 0; got {self.gains}")


class LevantCore:
    """The differentiator's equations, usable inside other observers."""

    def __init__(self, gains):
        self.g = tuple(gains)
        self.n = len(self.g) - 1
        n = self.n
        self.pw = tuple((n - i) / (n + 1 - i) for i in range(n + 1))

    def v(self, z, f):
        """(v_0, ..., v_n) for the input f."""
        out = []
        prev = f
        g, pw, n = self.g, self.pw, self.n
        for i in range(n + 1):
            e = z[i] - prev
            vi = -g[i] * (abs(e) ** pw[i] if pw[i] else 1.0) * sign(e)
            if i < n:
                vi += z[i + 1]
            out.append(vi)
            prev = vi
        return out


    # -- the implicit (backward) Euler discretisation ----------------------------------------
    #
    # With sigma = z_0 - f the recursive form (3.1) is, wherever sigma != 0, the non-recursive one
    #     z_i' = -c_(i+1) |sigma|^((n-i)/(n+1)) sign(sigma) + z_(i+1),   z_n' = -c_(n+1) sign(sigma),
    #     c_0 = 1,  c_(i+1) = l_i c_i^((n-i)/(n+1-i))
    # (e_i = z_i - v_(i-1) = c_i |sigma|^((n+1-i)/(n+1)) sign(sigma) by induction), and at sigma = 0 the
    # sign is the set [-1, 1]. Backward Euler of it ends at the new sample's f+ and reduces to one scalar
    # inclusion in sigma+, monotone, with a unique solution (Mojallizadeh, Brogliato and Acary 2021,
    # "Time-discretizations of differentiators: design of implicit algorithms and comparative analysis",
    # IJRNC 31; Carvajal-Rubio, Loukianov, Sanchez-Torres and Defoort 2021; Acary and Brogliato 2010):
    #     sigma+ + sum_j h^(j+1) c_(j+1) |sigma+|^((n-j)/(n+1)) Sign(sigma+)  contains  b,
    #     b = sum_j h^j z_j - f+.
    # If |b| <= h^(n+1) c_(n+1), sigma+ = 0 and the differentiator sits exactly on its sliding set
    # (no chattering in its states or in the rates of the output map); otherwise, with
    # |sigma+| = rho^(n+1), rho is the positive root of the polynomial
    #     rho^(n+1) + sum_(j<n) h^(j+1) c_(j+1) rho^(n-j) + h^(n+1) c_(n+1) - |b|,
    # increasing and convex for rho > 0: Newton from rho = |b|^(1/(n+1)) (above the root) converges
    # monotonically.

    def nonrecursive_gains(self) -> tuple[float, ...]:
        """(c_1, ..., c_(n+1)) of the non-recursive form."""
        c, out = 1.0, []
        for i, li in enumerate(self.g):
            c = li * c ** self.pw[i] if self.pw[i] else li
            out.append(c)
        return tuple(out)

    def implicit_step(self, z, f_new: float, h: float):
        """The state after one backward-Euler step of length h ending at the input f_new."""
        n = self.n
        c = self.nonrecursive_gains()
        b = sum(h ** j * z[j] for j in range(n + 1)) - f_new
        top = h ** (n + 1) * c[n]
        if abs(b) <= top:
            sigma, s = 0.0, b / top
            psi = [0.0] * n + [s]
        else:
            a = [h ** (j + 1) * c[j] for j in range(n)]
            target = abs(b) - top
            rho = abs(b) ** (1.0 / (n + 1))
            for _ in range(60):
                p = rho ** (n + 1) + sum(a[j] * rho ** (n - j) for j in range(n)) - target
                dp = (n + 1) * rho ** n + sum(a[j] * (n - j) * rho ** (n - j - 1) for j in range(n))
                step = p / dp
                rho -= step
                if abs(step) <= 1e-15 * max(rho, 1e-300):
                    break
            sg = 1.0 if b > 0 else -1.0
            sigma = sg * rho ** (n + 1)
            psi = [sg * rho ** (n - j) for j in range(n)] + [sg]
        # back-substitution from the last row: z_n+ = z_n - h c_(n+1) s, z_i+ = z_i + h (-c_(i+1) psi_i + z_(i+1)+)
        out = [0.0] * (n + 1)
        out[n] = z[n] - h * c[n] * psi[n]
        for i in range(n - 1, 0, -1):
            out[i] = z[i] + h * (-c[i] * psi[i] + out[i + 1])
        out[0] = f_new + sigma            # = z_0 + h (-c_1 psi_0 + z_1+), exactly f_new on the sliding set
        return tuple(out)


class Levant(OdeObserver):
    """Levant differentiator of the measured angle: x2_hat = z_1, and higher derivatives."""
    Params = LevantParams
    name = "levant"
    uses_pressures = False

    def configure(self):
        self.core = LevantCore(self.p.gains)

    def initial(self, y1, y3):
        return (y1,) + (0.0,) * self.core.n

    def rhs(self, z, y1, y3, u):
        return tuple(self.core.v(z, y1))

    imex = True

    def imex_step(self, z, y1, y3, u, h):
        """Backward Euler of the differentiator (see LevantCore.implicit_step)."""
        return self.core.implicit_step(z, y1, h)

    def output(self, z, y1, y3, u):
        v = self.core.v(z, y1)
        names = tuple(f"x{i + 1}" for i in range(len(z)))
        return Estimate(observer=self.name, states=tuple(z), state_names=names, rates=tuple(v))


@dataclass(frozen=True)
class DifferentiatorParams(OdeParams):
    """Parameters of an observer built on Levant's differentiator (3.1)."""
    levant_gains: tuple[float, ...] = pfield((5.0, 5.0, 10.0), doc="lambda_1..3 of the differentiator (3.1) "
                                             "that gives x2_hat")


class WithDifferentiator(OdeObserver):
    """Base of the dual disturbance estimators whose velocity comes from Levant's differentiator of
    x1 (DOB (3.6)/(3.16), UDE (3.39)-(3.40)): the state is (differentiator states..., s1, s2);
    ``params.levant_gains`` set the differentiator.

    Each estimates the lumped disturbance of one channel of (2.6) from the model's residual:

        channel 1:  x2' = x3 + f1(x2) + d1           (x = x2_hat, a + b = x3 + f1(x2_hat))
        channel 2:  x3' = g2(x3, u) u + f2 + d2       (x = x3,     a + b = g2 u + f2(x2_hat, x3))

    with its own first-order law in :meth:`channel`.
    """

    def configure(self):
        self.lev = LevantCore(self.p.levant_gains)

    def split(self, z, y1):
        """(v, x2_hat, x2_hat', own states) for the state z."""
        n = self.lev.n
        v = self.lev.v(z[:n + 1], y1)
        return v, z[1], v[1], z[n + 1:]

    def initial(self, y1, y3):
        return (y1,) + (0.0,) * self.lev.n + self.initial_channels(y3)

    def initial_channels(self, y3: float) -> tuple:
        """(s1, s2) at the first sample: d1_hat = d2_hat = 0."""
        raise NotImplementedError

    names = ("x1", "x2", "x3")

    def parts(self, z, y1, y3, u):
        """(v, x2_hat, x2_hat', d1_hat, d2_hat, own state rates, d1_hat')."""
        m = self.model
        v, x2h, dx2h, (s1, s2) = self.split(z, y1)
        d1, ds1 = self.channel(1, s1, x2h, y3, m.f_mech(y1, x2h))
        d2, ds2 = self.channel(2, s2, y3, m.g_in(y1, y3, u) * u, m.f_press(y1, x2h, y3))
        return v, x2h, dx2h, d1, d2, (ds1, ds2), self.d1_rate(ds1, dx2h)

    def channel(self, i: int, s: float, x: float, a: float, b: float) -> tuple[float, float]:
        """(d_i hat, s_i') of channel i from its state s_i, the channel's variable x and the model
        terms a + b of its residual."""
        raise NotImplementedError

    def d1_rate(self, ds1: float, dx2h: float) -> float:
        """d1_hat' (what backstepping's analytic alpha_2' needs)."""
        raise NotImplementedError

    def rhs(self, z, y1, y3, u):
        v, _, _, _, _, own, _ = self.parts(z, y1, y3, u)
        return tuple(v) + tuple(own)

    def output(self, z, y1, y3, u):
        v, x2h, dx2h, d1, d2, _, dd1 = self.parts(z, y1, y3, u)
        return Estimate(observer=self.name, states=(z[0], x2h, y3), state_names=self.names,
                        rates=(v[0], dx2h, float("nan")), d1=d1, d2=d2, d1_rate=dd1)
