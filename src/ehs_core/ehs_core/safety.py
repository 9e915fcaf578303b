"""Input validation in front of every controller.

Bad sensor data never reaches the actuator: a sample with NaN/inf, an invalid
flag, an out-of-range value, a sample counter or stamp that does not advance, or a
stamp older than ``max_age`` (when the caller passes the sample's ``age``) makes the control
stack output its safe value (0 V / 0 rad/s) with the reason.

Value faults (NaN/inf, invalid flag, out of range) latch until
:meth:`SensorGuard.reset` unless ``latch`` is false: the data source is broken.
Timing faults (stale counter or stamp, too old) are transient: that sample gets
the safe value and the next fresh one is used again; a source that stays silent
is the watchdog's business (hardware bridge).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import ConfigError, ParamSet, pfield
from .signals import Measurement


@dataclass(frozen=True)
class GuardParams(ParamSet):
    angle_min: float = pfield(-2 * math.pi, doc="lowest plausible angle", unit="rad")
    angle_max: float = pfield(2 * math.pi, doc="highest plausible angle", unit="rad")
    pressure_min: float = pfield(-1.0e6, doc="lowest plausible chamber pressure", unit="Pa")
    pressure_max: float = pfield(4.0e7, doc="highest plausible chamber pressure", unit="Pa")
    use_pressures: bool = pfield(True, doc="pressures are required (checked) by this controller")
    max_age: float = pfield(0.0, doc="oldest acceptable sample age in real time; 0 = no age check",
                            unit="s", lo=0.0)
    latch: bool = pfield(True, doc="a value fault (NaN, invalid, out of range) holds the safe value until reset")

    def validate(self):
        if self.angle_max <= self.angle_min:
            raise ConfigError("angle_max", f"must exceed angle_min ({self.angle_min})")
        if self.pressure_max <= self.pressure_min:
            raise ConfigError("pressure_max", f"must exceed pressure_min ({self.pressure_min})")


class SensorGuard:
    def __init__(self, p: GuardParams):
        self.p = p
        self.reset()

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
            # accepted samples (and, unlatched, any sample that moves forward) advance the clock
            forward = (self.last_k is None or m.k > self.last_k) and \
                      (self.last_t is None or m.t > self.last_t)
            if math.isfinite(m.t) and forward:
                self.last_k, self.last_t = m.k, m.t
        return reason

    def _check(self, m: Measurement, age: float | None) -> tuple[str, bool]:
        """(reason, is_timing_fault)."""
        p = self.p
        if not math.isfinite(m.t):
            return f"sample {m.k}: stamp is not finite ({m.t})", False
        if self.last_k is not None and m.k <= self.last_k:
            return f"sample {m.k}: stale (counter did not advance past {self.last_k})", True
        if self.last_t is not None and m.t <= self.last_t:
            return f"sample {m.k}: stale stamp {m.t:.6f} s (previous {self.last_t:.6f} s)", True
        if age is not None and p.max_age > 0.0 and age > p.max_age:
            return f"sample {m.k}: stale, {1e3 * age:.1f} ms old (limit {1e3 * p.max_age:.1f} ms)", True
        if not m.angle_valid:
            return f"sample {m.k}: angle flagged invalid", False
        if not math.isfinite(m.angle):
            return f"sample {m.k}: angle is {m.angle}", False
        if not (p.angle_min <= m.angle <= p.angle_max):
            return f"sample {m.k}: angle {m.angle:.4f} rad outside [{p.angle_min:.4f}, {p.angle_max:.4f}]", False
        if p.use_pressures:
            for name, v, ok in (("p1", m.p1, m.p1_valid), ("p2", m.p2, m.p2_valid)):
                if not ok:
                    return f"sample {m.k}: {name} flagged invalid", False
                if not math.isfinite(v):
                    return f"sample {m.k}: {name} is {v}", False
                if not (p.pressure_min <= v <= p.pressure_max):
                    return f"sample {m.k}: {name} {v:.4g} Pa outside [{p.pressure_min:.4g}, {p.pressure_max:.4g}]", False
        return "", False
