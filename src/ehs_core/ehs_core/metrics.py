"""Tracking-performance indexes.

M_e (3.41), mu_e (3.42) and sigma_e (3.43) over the samples of a steady-state
window, plus IAE and RMS.  (3.43) is the standard deviation of |e|; (7.49) writes
mu_e - e_i instead of mu_e - |e_i|, which we read as a typo (interpretation M-1).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

RAD2DEG = 180.0 / math.pi


@dataclass(frozen=True)
class TrackingMetrics:
    M_e: float        # max |e|                         (3.41)
    mu_e: float       # mean |e|                        (3.42)
    sigma_e: float    # std of |e| about mu_e           (3.43)
    iae: float        # integral of |e| dt over the window
    rms: float        # sqrt(mean e^2)
    n: int            # samples in the window
    t0: float
    t1: float

    def scaled(self, k: float) -> "TrackingMetrics":
        """Metrics in other units (e.g. k = 180/pi for degrees); n and the window stay."""
        return TrackingMetrics(self.M_e * k, self.mu_e * k, self.sigma_e * k, self.iae * k,
                               self.rms * k, self.n, self.t0, self.t1)

    def as_dict(self) -> dict:
        return asdict(self)


class WindowError(ValueError):
    pass


def tracking_metrics(t, e, t0: float | None = None, t1: float | None = None) -> TrackingMetrics:
    """Indexes of the error samples ``e`` whose times ``t`` lie in [t0, t1].

    ``t`` must be non-decreasing.  A window that holds no sample is an error.
    """
    if len(t) != len(e):
        raise ValueError("t and e differ in length")
    if len(t) == 0:
        raise WindowError("no samples")
    lo = t[0] if t0 is None else t0
    hi = t[-1] if t1 is None else t1
    if hi < lo:
        raise WindowError(f"window [{lo}, {hi}] is empty")
    eps = 1e-9
    sel_t, sel_e = [], []
    for ti, ei in zip(t, e):
        if lo - eps <= ti <= hi + eps:
            sel_t.append(ti)
            sel_e.append(ei)
    n = len(sel_e)
    if n == 0:
        raise WindowError(f"window [{lo}, {hi}] s holds no sample; the run covers [{t[0]}, {t[-1]}] s")
    a = [abs(v) for v in sel_e]
    if not all(math.isfinite(v) for v in a):
        raise ValueError("error samples contain NaN or inf")
    M = max(a)
    mu = sum(a) / n
    sigma = math.sqrt(sum((v - mu) ** 2 for v in a) / n)
    rms = math.sqrt(sum(v * v for v in sel_e) / n)
    iae = 0.0
    for i in range(1, n):   # trapezoidal rule on the window's samples
        iae += 0.5 * (a[i] + a[i - 1]) * (sel_t[i] - sel_t[i - 1])
    return TrackingMetrics(M, mu, sigma, iae, rms, n, sel_t[0], sel_t[-1])
