"""Input validation in front of every controller.

Bad sensor data never reaches the actuator: a sample with NaN/inf, an invalid flag, an
out-of-range value (the angle also outside the actuator's stroke), a sample counter or stamp
that does not advance, a stamp before the run, or (when the caller passes the sample's ``age``)
a stamp older than ``max_age`` or as far in the future makes the control stack output its safe
value (0 V / 0 rad/s) with the reason.  Every field is checked before anything computes with it.

Value faults (NaN/inf, invalid flag, out of range, a stamp that is not finite) latch until
:meth:`SensorGuard.reset` unless ``latch`` is false: the data source is broken.  Timing faults
(stale counter or stamp, too old, from the future) are transient: that sample gets the safe value
and the next fresh one is used again; a source that stays silent is the watchdogs' business
(the controller's sensor timeout, the bridge's).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import ConfigError, ParamSet, pfield
from .signals import Measurement


@dataclass(frozen=True)
class GuardParams(ParamSet):
    angle_min: float = pfield(-2 * math.pi, doc="lowest plausible angle (the actuator's stroke narrows it where "
                              "the model has one)", unit="rad", lo=-100.0, hi=100.0)
    angle_max: float = pfield(2 * math.pi, doc="highest plausible angle (the actuator's stroke narrows it where "
                              "the model has one)", unit="rad", lo=-100.0, hi=100.0)
    pressure_min: float = pfield(-1.0e6, doc="lowest plausible chamber pressure", unit="Pa", lo=-1.0e7, hi=1.0e9)
    pressure_max: float = pfield(4.0e7, doc="highest plausible chamber pressure", unit="Pa", lo=-1.0e7, hi=1.0e9)
    use_pressures: bool = pfield(True, doc="check the pressures even when neither the controller nor the observer "
                                 "reads them (they are always checked when one does)")
    max_age: float = pfield(0.02, doc="real time: oldest acceptable sample age, and how far in the future a stamp "
                            "may lie (0 = no age check; lockstep never checks it)", unit="s", lo=0.0, hi=10.0)
    latch: bool = pfield(True, doc="a value fault (NaN, invalid, out of range) holds the safe value until reset")
    sensor_timeout: float = pfield(0.05, doc="real time: no sensor sample for this long is reported on "
                                   "/diagnostics and in the log at once (the actuator's own watchdog stops it)",
                                   unit="s", lo=0.0, lo_open=True, hi=10.0)

    def validate(self):
        if self.angle_max <= self.angle_min:
            raise ConfigError("angle_max", f"must exceed angle_min ({self.angle_min})")
        if self.pressure_max <= self.pressure_min:
            raise ConfigError("pressure_max", f"must exceed pressure_min ({self.pressure_min})")


class SensorGuard:
    """The checks of one sample.  ``stroke`` (lo, hi) is the actuator's physical angle range (the
    nominal model's), which narrows the configured angle limits; ``needs_pressures``: the controller
    or the observer reads the pressures, so they are checked whatever ``use_pressures`` says."""

    def __init__(self, p: GuardParams, stroke: tuple = (-math.inf, math.inf), needs_pressures: bool = False):
        self.stroke = stroke
        self.needs_pressures = needs_pressures
        self.configure(p)
        self.reset()

    def configure(self, p: GuardParams) -> None:
        """New (validated) limits, from the next sample on."""
        self.p = p
        self.angle_lo = max(p.angle_min, self.stroke[0])
        self.angle_hi = min(p.angle_max, self.stroke[1])
        self.pressures = p.use_pressures or self.needs_pressures

    def reset(self):
        self.last_k: int | None = None
        self.last_t: float | None = None
        self.latched: str = ""

    def check(self, m: Measurement, age: float | None = None) -> str:
        """Return '' when ``m`` may be used, else the reason it may not.

        ``age`` is how old the sample is on arrival [s], measured by the caller on the
        clock that stamped it (the core reads no clock); None skips the age check.
        """
        reason, timing = self._check(m, age)
        if reason:
            if self.p.latch and not timing and not self.latched:
                self.latched = reason
        elif self.latched:
            reason = f"latched: {self.latched}"
        if not reason or timing or not self.p.latch:
            # accepted samples (and late or, unlatched, faulty ones that move forward) advance the
            # clock; a stamp before the run or from the future never does
            forward = (self.last_k is None or m.k > self.last_k) and \
                      (self.last_t is None or m.t > self.last_t)
            future = age is not None and self.p.max_age > 0.0 and age < -self.p.max_age
            if math.isfinite(m.t) and m.t >= 0.0 and forward and not future:
                self.last_k, self.last_t = m.k, m.t
        return reason

    def _check(self, m: Measurement, age: float | None) -> tuple[str, bool]:
        """(reason, is_timing_fault)."""
        reason = self._timing(m, age)
        if reason:
            return reason, not reason.endswith(self._NOT_FINITE)
        return self.values(m), False

    _NOT_FINITE = "is not finite"

    def _timing(self, m: Measurement, age: float | None) -> str:
        p = self.p
        if not math.isfinite(m.t):
            return f"sample {m.k}: stamp {m.t} {self._NOT_FINITE}"
        if m.t < 0.0:
            return f"sample {m.k}: stamp {m.t:.6f} s before the run's first sample"
        if self.last_k is not None and m.k <= self.last_k:
            return f"sample {m.k}: stale (counter did not advance past {self.last_k})"
        if self.last_t is not None and m.t <= self.last_t:
            return f"sample {m.k}: stale stamp {m.t:.6f} s (previous {self.last_t:.6f} s)"
        if age is not None and p.max_age > 0.0:
            if age > p.max_age:
                return f"sample {m.k}: stale, {1e3 * age:.1f} ms old (limit {1e3 * p.max_age:.1f} ms)"
            if age < -p.max_age:
                return f"sample {m.k}: stamped {-1e3 * age:.1f} ms in the future (limit {1e3 * p.max_age:.1f} ms)"
        return ""

    def values(self, m: Measurement) -> str:
        """'' when every value of ``m`` is plausible, else why not (a value fault: NaN, invalid, range)."""
        p = self.p
        if not m.angle_valid:
            return f"sample {m.k}: angle flagged invalid"
        if not math.isfinite(m.angle):
            return f"sample {m.k}: angle is {m.angle}"
        if not (self.angle_lo <= m.angle <= self.angle_hi):
            return f"sample {m.k}: angle {m.angle:.4f} rad outside [{self.angle_lo:.4f}, {self.angle_hi:.4f}]"
        if self.pressures:
            for name, v, ok in (("p1", m.p1, m.p1_valid), ("p2", m.p2, m.p2_valid)):
                if not ok:
                    return f"sample {m.k}: {name} flagged invalid"
                if not math.isfinite(v):
                    return f"sample {m.k}: {name} is {v}"
                if not (p.pressure_min <= v <= p.pressure_max):
                    return f"sample {m.k}: {name} {v:.4g} Pa outside [{p.pressure_min:.4g}, {p.pressure_max:.4g}]"
        return ""

    def check_resend(self, m: Measurement) -> str:
        """A repeated sample (a lockstep resend): '' if its values pass, else the value fault (which
        latches like any other).  The counter's repeat itself is not a fault here."""
        reason = "" if math.isfinite(m.t) else f"sample {m.k}: stamp {m.t} {self._NOT_FINITE}"
        reason = reason or self.values(m)
        if reason and self.p.latch and not self.latched:
            self.latched = reason
        elif not reason and self.latched:
            reason = f"latched: {self.latched}"
        return reason
