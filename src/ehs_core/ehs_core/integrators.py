"""Fixed-step explicit Runge-Kutta 4 on tuples of plain floats.

The thesis simulations use a fixed-step RK4 at T = 1 ms (Ch. 3.3.1, 4.3).  The
simulator calls :func:`rk4` with ``substeps`` sub-intervals per sample so that
stiff friction (Ch. 5, Ch. 6) can be resolved; the step is chosen by a
convergence check, never silently.

For speed the step is unrolled per state dimension (generated once and cached):
a generic ``zip``/comprehension RK4 costs ~3 us per step on 3 states in CPython,
the unrolled one ~0.6 us, which is what lets the plant run 20 sub-steps per
sample in a lockstep loop at thousands of samples per second.
"""
from __future__ import annotations

import math
from functools import lru_cache


@lru_cache(maxsize=None)
def _unrolled(n: int):
    xs = [f"x{i}" for i in range(n)]
    lines = [f"def step(f, t, x, h):",
             f"    {', '.join(xs)}{',' if n == 1 else ''} = x",
             "    hh = 0.5 * h",
             "    k1 = f(t, x)"]
    lines.append(f"    k2 = f(t + hh, ({', '.join(f'{v} + hh * k1[{i}]' for i, v in enumerate(xs))},))")
    lines.append(f"    k3 = f(t + hh, ({', '.join(f'{v} + hh * k2[{i}]' for i, v in enumerate(xs))},))")
    lines.append(f"    k4 = f(t + h, ({', '.join(f'{v} + h * k3[{i}]' for i, v in enumerate(xs))},))")
    lines.append("    h6 = h / 6.0")
    terms = ", ".join(f"{v} + h6 * (k1[{i}] + 2.0 * k2[{i}] + 2.0 * k3[{i}] + k4[{i}])" for i, v in enumerate(xs))
    lines.append(f"    return ({terms},)")
    ns: dict = {}
    exec("\n".join(lines), ns)  # noqa: S102 - generated from the fixed template above
    return ns["step"]


def rk4_step(f, t: float, x, h: float):
    """One classical RK4 step of ``x' = f(t, x)`` (x a tuple of floats)."""
    return _unrolled(len(x))(f, t, tuple(x), h)


def rk4(f, t: float, x, dt: float, substeps: int = 1):
    """Integrate from t to t + dt in ``substeps`` equal RK4 steps."""
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    step = _unrolled(len(x))
    x = tuple(x)
    h = dt / substeps
    for i in range(substeps):
        x = step(f, t + i * h, x, h)
    return x


def rk4_array(f, t: float, x, dt: float, substeps: int = 1):
    """:func:`rk4` for a numpy state vector (observers with hundreds of states, e.g. the
    RBF weights of Ch. 5); ``f`` returns an array of the same shape."""
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    h = dt / substeps
    hh, h6 = 0.5 * h, h / 6.0
    for i in range(substeps):
        ti = t + i * h
        k1 = f(ti, x)
        k2 = f(ti + hh, x + hh * k1)
        k3 = f(ti + hh, x + hh * k2)
        k4 = f(ti + h, x + h * k3)
        x = x + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def solve_tanh(b: float, c: float, k: float) -> float:
    """The x with ``x + c tanh(k x) = b`` (c, k >= 0): the implicit Euler step of ``x' = -a tanh(k x) + r``
    with c = h a, b = x_old + h r, which is what a steep smoothed sign (a sliding-mode injection
    tanh(e/eps), a Coulomb friction tanh(tau1 x2)) needs at a step h far beyond 1/(a k).

    The left side is strictly increasing, so the root is unique and lies in [b - c, b + c]; Newton's
    method on that bracket, with a bisection step whenever Newton would leave it, converges in a few
    iterations (about 4-8 at the project's gains).  This is the implicit discretisation of the
    set-valued sign of Acary and Brogliato (2010), "Implicit Euler numerical scheme and chattering-free
    implementation of sliding mode systems", Systems & Control Letters 59, with the sign regularised by
    the thesis's boundary layer (Remark 4-3)."""
    if c <= 0.0 or k <= 0.0:
        return b
    lo, hi = b - c, b + c
    x = b / (1.0 + c * k)          # the root of the linearisation at 0: exact inside the layer
    if not lo <= x <= hi:
        x = 0.5 * (lo + hi)
    tanh = math.tanh
    for _ in range(60):
        t = tanh(k * x)
        g = x + c * t - b
        if g > 0.0:
            hi = x
        elif g < 0.0:
            lo = x
        else:
            return x
        xn = x - g / (1.0 + c * k * (1.0 - t * t))
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 1e-14 * (1.0 + abs(x)):
            return xn
        x = xn
    return x
