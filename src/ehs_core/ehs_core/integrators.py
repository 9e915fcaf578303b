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
