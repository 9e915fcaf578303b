"""Identification signals: multisine, chirp, PRBS and slow ramps (issue 19; docs/identification.md).

Each is a function of the run time only (no clock, no state): the same sample gets the same value in
the offline batch, in lockstep and on the bench.  Two places use them:

* as a **reference** (``trajectory.type: multisine | chirp | ramps``): the loop's low-gain PID follows it;
  every shape has analytic derivatives up to third order (the :class:`~ehs_core.signals.Reference`);
* as an **input excitation** (the controller's ``excitation`` section): added to the controller's
  command before the output limit, the standard way of identifying in closed loop - the external
  signal is uncorrelated with the noise, so the command and the responses can be used as if recorded
  in open loop while the feedback keeps the actuator inside its stroke (Ljung, *System Identification*,
  2nd ed., 1999, Sec. 13.4, the "direct approach").

Signals:

* ``Multisine``: a sum of ``n_tones`` sines on harmonics of 1/``period`` between ``f_lo`` and ``f_hi``
  (logarithmically spaced, one per harmonic at most) with Schroeder's phases
  phi_i = -pi i (i - 1) / n (Schroeder, "Synthesis of low-peak-factor signals and binary sequences
  with low autocorrelation", IEEE Trans. Inf. Theory 16(1), 1970), scaled so that its peak over one
  period is ``amplitude``.  Periodic: the spectrum has energy at the chosen lines only.
* ``Chirp``: A sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))), the frequency sweeping linearly from f0 to f1 in
  T, repeated.
* ``PRBS``: a maximal-length binary sequence of a Fibonacci LFSR of ``order`` (period 2^order - 1
  clocks), +-``amplitude``, one bit per ``clock`` seconds; flat spectrum up to about 0.44 / clock.
  Piecewise constant: as a reference its derivatives are zero (use it as an input excitation).
* ``Ramps``: triangles between offset - A and offset + A at each of ``n_speeds`` speeds from
  ``speed_min`` to ``speed_max`` (log-spaced), each speed up and down once: the slow, constant-speed
  motion from which friction (2.9)'s B phi' + A_f S_f(phi') is read speed by speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import ConfigError, ParamSet, pfield

TWO_PI = 2.0 * math.pi

# taps (1-based bit positions) of maximal-length Fibonacci LFSRs: x^n + x^m + 1 or with four taps
# (Xilinx XAPP052, "Efficient Shift Registers, LFSR Counters, and Long Pseudo-Random Sequence Generators", 1996)
LFSR_TAPS = {
    5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7), 11: (11, 9),
    12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1), 15: (15, 14), 16: (16, 15, 13, 4),
}


class Multisine:
    """sum_i a sin(2 pi f_i t + phi_i), Schroeder phases, peak ``amplitude`` over a period."""

    def __init__(self, amplitude: float, f_lo: float, f_hi: float, n_tones: int, period: float,
                 offset: float = 0.0):
        if period <= 0.0:
            raise ConfigError("period", "must be > 0")
        h_lo = max(1, math.ceil(f_lo * period - 1e-9))
        h_hi = math.floor(f_hi * period + 1e-9)
        if h_hi < h_lo:
            raise ConfigError("f_hi", f"no harmonic of 1/period = {1.0 / period:g} Hz lies in [{f_lo:g}, {f_hi:g}] Hz")
        n = max(1, int(n_tones))
        if n == 1 or h_hi == h_lo:
            harms = [h_lo]
        else:
            harms = sorted({int(round(h_lo * (h_hi / h_lo) ** (i / (n - 1)))) for i in range(n)})
        self.freqs = tuple(h / period for h in harms)
        m = len(harms)
        self.phases = tuple(-math.pi * i * (i - 1) / m for i in range(1, m + 1))
        self.period = period
        self.offset = offset
        self._a = 1.0
        # the peak over one period on a fine grid (20 points per period of the highest tone)
        npts = max(2000, int(20 * self.freqs[-1] * period))
        peak = max(abs(self._raw(j * period / npts)) for j in range(npts))
        self._a = amplitude / peak if peak > 0.0 else 0.0

    def _raw(self, t: float) -> float:
        return sum(math.sin(TWO_PI * f * t + ph) for f, ph in zip(self.freqs, self.phases))

    def __call__(self, t: float):
        """(s, s', s'', s''') at t."""
        s = s1 = s2 = s3 = 0.0
        for f, ph in zip(self.freqs, self.phases):
            w = TWO_PI * f
            sn, cs = math.sin(w * t + ph), math.cos(w * t + ph)
            s += sn
            s1 += w * cs
            s2 -= w * w * sn
            s3 -= w ** 3 * cs
        a = self._a
        return self.offset + a * s, a * s1, a * s2, a * s3


class Chirp:
    """A sin(phi(t)), phi = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)), tau = t mod T."""

    def __init__(self, amplitude: float, f0: float, f1: float, sweep_time: float, offset: float = 0.0):
        if sweep_time <= 0.0:
            raise ConfigError("sweep_time", "must be > 0")
        self.A, self.f0, self.f1, self.T, self.offset = amplitude, f0, f1, sweep_time, offset

    def __call__(self, t: float):
        tau = math.fmod(t, self.T) if t >= 0.0 else 0.0
        k = (self.f1 - self.f0) / self.T
        ph = TWO_PI * (self.f0 * tau + 0.5 * k * tau * tau)
        p1 = TWO_PI * (self.f0 + k * tau)
        p2 = TWO_PI * k
        s, c = math.sin(ph), math.cos(ph)
        A = self.A
        return (self.offset + A * s, A * c * p1, A * (c * p2 - s * p1 * p1),
                A * (-c * p1 ** 3 - 3.0 * s * p1 * p2))


class PRBS:
    """+-amplitude, the bits of a maximal-length LFSR of ``order``, one per ``clock`` seconds."""

    def __init__(self, amplitude: float, order: int, clock: float, seed: int = 1, offset: float = 0.0):
        if order not in LFSR_TAPS:
            raise ConfigError("order", f"must be one of {sorted(LFSR_TAPS)}; got {order}")
        if clock <= 0.0:
            raise ConfigError("clock", "must be > 0")
        taps = LFSR_TAPS[order]
        n = (1 << order) - 1
        state = (seed % n) + 1                 # any non-zero state
        bits = []
        for _ in range(n):
            bits.append(state & 1)
            fb = 0
            for tp in taps:
                fb ^= (state >> (order - tp)) & 1
            state = (state >> 1) | (fb << (order - 1))
        self.bits = bytes(bits)
        self.A, self.clock, self.offset = amplitude, clock, offset

    @property
    def period(self) -> float:
        return len(self.bits) * self.clock

    def __call__(self, t: float):
        i = int(math.floor(t / self.clock + 1e-9)) % len(self.bits) if t >= 0.0 else 0
        return (self.offset + (self.A if self.bits[i] else -self.A), 0.0, 0.0, 0.0)


class Ramps:
    """offset -+ A triangles, at n speeds from speed_min to speed_max (log-spaced), up then down at each."""

    def __init__(self, amplitude: float, speed_min: float, speed_max: float, n_speeds: int, offset: float = 0.0):
        if amplitude <= 0.0:
            raise ConfigError("amplitude", "must be > 0 for ramps")
        if not 0.0 < speed_min <= speed_max:
            raise ConfigError("speed_min", f"must satisfy 0 < speed_min <= speed_max; got {speed_min}, {speed_max}")
        n = max(1, int(n_speeds))
        self.speeds = tuple(speed_min * (speed_max / speed_min) ** (i / (n - 1)) if n > 1 else speed_min
                            for i in range(n))
        self.A, self.offset = amplitude, offset
        # each speed: from -A up to +A, then back down to -A; the run starts at -A
        self.legs = []
        t = 0.0
        for v in self.speeds:
            d = 2.0 * amplitude / v
            self.legs.append((t, t + d, v, -1.0))       # up: from -A
            self.legs.append((t + d, t + 2 * d, -v, 1.0))  # down: from +A
            t += 2 * d
        self.duration = t

    def __call__(self, t: float):
        if t <= 0.0:
            return (self.offset - self.A, 0.0, 0.0, 0.0)
        tau = math.fmod(t, self.duration)
        for t0, t1, v, start in self.legs:
            if tau < t1:
                return (self.offset + start * self.A + v * (tau - t0), v, 0.0, 0.0)
        return (self.offset - self.A, 0.0, 0.0, 0.0)


EXCITATIONS = ("none", "multisine", "chirp", "prbs")


@dataclass(frozen=True)
class ExcitationParams(ParamSet):
    """``excitation.*`` of the controller: a signal added to the command (closed-loop identification)."""
    type: str = pfield("none", doc="signal added to the controller's command before the output limit: none, "
                       "multisine, chirp or prbs (ehs_core.excitation; docs/identification.md)", choices=EXCITATIONS,
                       runtime=False)
    amplitude: float = pfield(0.0, doc="peak value (multisine: over a period; chirp, prbs: the amplitude)",
                              unit="V or rad/s", lo=0.0, hi=1.0e4, runtime=False)
    f_lo: float = pfield(0.5, doc="multisine: lowest tone; chirp: start frequency", unit="Hz", lo=0.0, hi=1.0e4,
                         runtime=False)
    f_hi: float = pfield(50.0, doc="multisine: highest tone; chirp: end frequency", unit="Hz", lo=0.0, hi=1.0e4,
                         runtime=False)
    n_tones: int = pfield(30, doc="multisine: number of tones (log-spaced harmonics of 1/period)", lo=1, hi=10000,
                          runtime=False)
    period: float = pfield(10.0, doc="multisine: period (its frequency resolution is 1/period); chirp: sweep time",
                           unit="s", lo=0.0, lo_open=True, hi=1.0e5, runtime=False)
    order: int = pfield(10, doc="prbs: LFSR order (period 2^order - 1 clocks)", lo=5, hi=16, runtime=False)
    clock: float = pfield(0.005, doc="prbs: bit period", unit="s", lo=0.0, lo_open=True, hi=100.0, runtime=False)
    seed: int = pfield(1, doc="prbs: the LFSR's start state", lo=0, runtime=False)
    t_start: float = pfield(0.0, doc="the excitation starts at this run time (the loop settles before)", unit="s",
                            lo=0.0, hi=1.0e6, runtime=False)
    t_end: float = pfield(0.0, doc="and ends at this run time (0 = the end of the run)", unit="s", lo=0.0, hi=1.0e6,
                          runtime=False)

    def validate(self):
        if self.type != "none" and self.amplitude <= 0.0:
            raise ConfigError("amplitude", f"must be > 0 for excitation '{self.type}'")
        if self.type in ("multisine", "chirp") and self.f_hi < self.f_lo:
            raise ConfigError("f_hi", f"must be >= f_lo ({self.f_lo:g})")
        if self.t_end and self.t_end <= self.t_start:
            raise ConfigError("t_end", f"must be after t_start ({self.t_start:g}) or 0")


class Excitation:
    """The input excitation of :class:`ExcitationParams`: ``value(t)`` [command units], 0 outside
    [t_start, t_end)."""

    def __init__(self, p: ExcitationParams):
        self.p = p
        if p.type == "multisine":
            self.sig = Multisine(p.amplitude, p.f_lo, p.f_hi, p.n_tones, p.period)
        elif p.type == "chirp":
            self.sig = Chirp(p.amplitude, p.f_lo, p.f_hi, p.period)
        elif p.type == "prbs":
            self.sig = PRBS(p.amplitude, p.order, p.clock, p.seed)
        else:
            self.sig = None

    @property
    def active(self) -> bool:
        return self.sig is not None

    def value(self, t: float) -> float:
        p = self.p
        if self.sig is None or t < p.t_start or (p.t_end and t >= p.t_end):
            return 0.0
        return self.sig(t - p.t_start)[0]
