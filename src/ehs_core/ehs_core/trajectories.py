"""Reference trajectories of Ch. 3-7 with analytic derivatives up to third order.

Every trajectory returns a :class:`~ehs_core.signals.Reference` in radians.  The
thesis gives most of them in degrees; ``unit: deg`` converts exactly.

Shapes:

* ``ramped_cosine``: offset + A (1 - cos(w t + phase)) (1 - exp(-lam t))
  covers (3.44), Ch4 slow/fast, (5.53), (5.54) and Ch7 cases 1 and 2;
* ``sine``: offset + A sin(w t + phase), covers Ch6 slow and fast;
* ``constant``: a set point (bench commissioning);
* ``multisine``, ``chirp``, ``ramps``: identification signals (ehs_core.excitation, issue 19):
  offset + a multisine or a chirp of peak ``amplitude``, or triangles offset -+ amplitude at speeds
  from ``speed_min`` to ``speed_max`` (in ``unit``/s) for the friction curve.

The presets below are the thesis's trajectories by name (``trajectory.type``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .excitation import Chirp, Multisine, Ramps
from .params import ConfigError, ParamSet, pfield
from .signals import Reference

DEG = math.pi / 180.0


@dataclass(frozen=True)
class TrajectoryParams(ParamSet):
    """``trajectory.*`` in a scenario.  ``type`` is a shape or a thesis preset name."""
    type: str = pfield(doc="shape (ramped_cosine, sine, constant; multisine, chirp, ramps for identification) or thesis preset (see PRESETS), whose shape "
                       "parameters are its own", runtime=False)
    amplitude: float = pfield(0.0, doc="amplitude A (shapes only)", unit="unit", lo=-1000.0, hi=1000.0)
    omega: float = pfield(0.0, doc="angular frequency w (shapes only)", unit="rad/s", lo=0.0, hi=1000.0)
    phase: float = pfield(0.0, doc="phase (shapes only)", unit="rad", lo=-100.0, hi=100.0)
    offset: float = pfield(0.0, doc="offset (shapes only)", unit="unit", lo=-1000.0, hi=1000.0)
    ramp_rate: float = pfield(1.0, doc="lam of the (1 - exp(-lam t)) start-up factor; 0 = none (shapes only)",
                              unit="1/s", lo=0.0, hi=1000.0)
    unit: str = pfield("deg", doc="unit of amplitude and offset (shapes only)", choices=("deg", "rad"))
    # identification shapes (issue 19; ehs_core.excitation)
    f_lo: float = pfield(0.05, doc="multisine: lowest tone; chirp: start frequency", unit="Hz", lo=0.0, hi=1.0e4)
    f_hi: float = pfield(2.0, doc="multisine: highest tone; chirp: end frequency", unit="Hz", lo=0.0, hi=1.0e4)
    n_tones: int = pfield(20, doc="multisine: number of tones", lo=1, hi=10000, runtime=False)
    period: float = pfield(20.0, doc="multisine: period (1/period is its frequency resolution); chirp: sweep time",
                           unit="s", lo=0.0, lo_open=True, hi=1.0e5, runtime=False)
    speed_min: float = pfield(0.02, doc="ramps: the slowest speed", unit="unit/s", lo=0.0, lo_open=True, hi=1.0e4,
                              runtime=False)
    speed_max: float = pfield(1.0, doc="ramps: the fastest speed", unit="unit/s", lo=0.0, lo_open=True, hi=1.0e4,
                              runtime=False)
    n_speeds: int = pfield(8, doc="ramps: number of speeds (log-spaced), each up and down once", lo=1, hi=1000,
                           runtime=False)

    def validate(self):
        if self.type not in SHAPES and self.type not in PRESETS:
            raise ConfigError("type", f"unknown trajectory '{self.type}'; valid: "
                                      f"{', '.join(sorted(SHAPES) + sorted(PRESETS))}")
        if self.type in SHAPES:
            # a shape parameter the shape does not read would be accepted and ignored
            used = SHAPE_FIELDS[self.type]
            for f in dataclasses.fields(self):
                if f.name not in used and f.name not in ("type", "unit") and getattr(self, f.name) != f.default:
                    raise ConfigError(f.name, f"the shape '{self.type}' does not use it (it reads "
                                              f"{', '.join(sorted(used))})")
            if self.type in ("multisine", "chirp") and self.f_hi < self.f_lo:
                raise ConfigError("f_hi", f"must be >= f_lo ({self.f_lo:g})")
            if self.type == "ramps" and self.speed_max < self.speed_min:
                raise ConfigError("speed_max", f"must be >= speed_min ({self.speed_min:g})")
        if self.type in PRESETS:
            # a preset's shape is the thesis's: a shape parameter beside it would be accepted and ignored
            for f in dataclasses.fields(self):
                if f.name != "type" and getattr(self, f.name) != f.default:
                    raise ConfigError(f.name, f"the preset '{self.type}' fixes the shape ({PRESETS[self.type][3]}); "
                                              f"choose a shape ({', '.join(sorted(SHAPES))}) to set {f.name}")


class RampedCosine:
    """offset + A (1 - cos(w t + phase)) (1 - exp(-lam t))."""

    def __init__(self, amplitude, omega, phase=0.0, offset=0.0, ramp_rate=1.0, scale=1.0):
        self.A = amplitude * scale
        self.w = omega
        self.ph = phase
        self.c0 = offset * scale
        self.lam = ramp_rate

    def __call__(self, t: float) -> Reference:
        A, w, lam = self.A, self.w, self.lam
        th = w * t + self.ph
        s, c = math.sin(th), math.cos(th)
        # c(t) = 1 - cos(th) and its derivatives
        c0, c1, c2, c3 = 1.0 - c, w * s, w * w * c, -w ** 3 * s
        if lam > 0.0:
            ex = math.exp(-lam * t)
            e0, e1, e2, e3 = 1.0 - ex, lam * ex, -lam ** 2 * ex, lam ** 3 * ex
        else:
            e0, e1, e2, e3 = 1.0, 0.0, 0.0, 0.0
        # Leibniz rule for the product c(t) e(t)
        r = self.c0 + A * c0 * e0
        r1 = A * (c1 * e0 + c0 * e1)
        r2 = A * (c2 * e0 + 2.0 * c1 * e1 + c0 * e2)
        r3 = A * (c3 * e0 + 3.0 * c2 * e1 + 3.0 * c1 * e2 + c0 * e3)
        return Reference(t, r, r1, r2, r3)


class Sine:
    """offset + A sin(w t + phase)."""

    def __init__(self, amplitude, omega, phase=0.0, offset=0.0, scale=1.0):
        self.A = amplitude * scale
        self.w = omega
        self.ph = phase
        self.c0 = offset * scale

    def __call__(self, t: float) -> Reference:
        A, w = self.A, self.w
        th = w * t + self.ph
        s, c = math.sin(th), math.cos(th)
        return Reference(t, self.c0 + A * s, A * w * c, -A * w * w * s, -A * w ** 3 * c)


class Constant:
    def __init__(self, offset, scale=1.0):
        self.c0 = offset * scale

    def __call__(self, t: float) -> Reference:
        return Reference(t, self.c0)


class _Shape:
    """An ehs_core.excitation signal (a tuple of value and three derivatives) as a Reference."""

    def __init__(self, sig):
        self.sig = sig

    def __call__(self, t: float) -> Reference:
        return Reference(t, *self.sig(t))


SHAPE_FIELDS = {
    "ramped_cosine": {"amplitude", "omega", "phase", "offset", "ramp_rate"},
    "sine": {"amplitude", "omega", "phase", "offset"},
    "constant": {"offset"},
    "multisine": {"amplitude", "offset", "f_lo", "f_hi", "n_tones", "period"},
    "chirp": {"amplitude", "offset", "f_lo", "f_hi", "period"},
    "ramps": {"amplitude", "offset", "speed_min", "speed_max", "n_speeds"},
}
SHAPES = set(SHAPE_FIELDS)

PI = math.pi
# name -> (shape, kwargs, unit, thesis source)
PRESETS = {
    "ch3": ("ramped_cosine", dict(amplitude=45.0, omega=PI / 2), "deg", "(3.44)"),
    "ch4_slow": ("ramped_cosine", dict(amplitude=45.0, omega=PI / 4), "deg", "Ch. 4.3.2, slow"),
    "ch4_fast": ("ramped_cosine", dict(amplitude=10.0, omega=3 * PI), "deg", "Ch. 4.3.2, fast (unit: T-1)"),
    "ch5_slow": ("ramped_cosine", dict(amplitude=PI / 8, omega=PI / 2), "rad", "(5.53)"),
    "ch5_fast": ("ramped_cosine", dict(amplitude=PI / 16, omega=2 * PI), "rad", "(5.54)"),
    "ch6_slow": ("sine", dict(amplitude=30.0, omega=0.1 * PI, phase=-PI / 2, offset=35.0), "deg", "Ch. 6.3.2 a/b"),
    "ch6_fast": ("sine", dict(amplitude=20.0, omega=PI, phase=-PI / 2, offset=25.0), "deg", "Ch. 6.3.2 c"),
    "ch7_case1": ("ramped_cosine", dict(amplitude=30.0, omega=0.1 * PI, offset=5.0), "deg", "Ch. 7.3.2 case 1"),
    "ch7_case2": ("ramped_cosine", dict(amplitude=20.0, omega=0.4 * PI, offset=5.0), "deg", "Ch. 7.3.2 case 2"),
}


def make_trajectory(params: TrajectoryParams):
    """Build the callable ``t -> Reference`` for ``params``."""
    if params.type in PRESETS:
        shape, kw, unit, _src = PRESETS[params.type]
    else:
        shape = params.type
        kw = dict(amplitude=params.amplitude, omega=params.omega, phase=params.phase,
                  offset=params.offset, ramp_rate=params.ramp_rate)
        unit = params.unit
    scale = DEG if unit == "deg" else 1.0
    p = params
    if shape == "multisine":
        return _Shape(Multisine(p.amplitude * scale, p.f_lo, p.f_hi, p.n_tones, p.period, p.offset * scale))
    if shape == "chirp":
        return _Shape(Chirp(p.amplitude * scale, p.f_lo, p.f_hi, p.period, p.offset * scale))
    if shape == "ramps":
        return _Shape(Ramps(p.amplitude * scale, p.speed_min * scale, p.speed_max * scale, p.n_speeds,
                            p.offset * scale))
    if shape == "ramped_cosine":
        return RampedCosine(scale=scale, **kw)
    if shape == "sine":
        kw.pop("ramp_rate", None)
        return Sine(scale=scale, **kw)
    return Constant(kw.get("offset", 0.0), scale=scale)
