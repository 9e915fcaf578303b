"""Sensor models of the simulator: what the bench's transducers would report.

* Encoder (Autonics E40H8-5000): ``ppr`` pulses per revolution, x``quadrature``
  decoding (20000 counts/rev by default).  An incremental count is the last edge
  passed: counts = floor(direction * (angle - zero) * counts_per_rad).
* Pressure transmitters (KOBOLD SEN-8700, 4-20 mA): Gaussian noise, a measuring
  range outside which the reading saturates and is flagged invalid, and an ADC of
  ``bits`` over the range (0 = no quantization).

Disabled sensors report the exact value (the thesis's Ch. 3-5 simulations).
Noise comes from a seeded ``random.Random``: runs are repeatable.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass

from .params import ConfigError, ParamSet, pfield
from .signals import Measurement


#: how far beyond its 4-20 mA range a transmitter's loop current goes when the pressure is beyond the
#: measuring range (NAMUR NE 43: it saturates at 4 - 0.2 = 3.8 mA and 20 + 0.5 = 20.5 mA; a current
#: below 3.6 or above 21 mA is a fault).  The simulated transmitters here and the bench emulator's
#: (ehs_hw_bridge.calibration.current_from_pressure) use this one band.
NE43_SATURATION_MARGIN_MA = (0.2, 0.5)

@dataclass(frozen=True)
class EncoderParams(ParamSet):
    enabled: bool = pfield(False, doc="quantize the angle like the incremental encoder", runtime=False)
    ppr: int = pfield(5000, doc="pulses per revolution", lo=1, hi=1 << 24, runtime=False)
    quadrature: int = pfield(4, doc="decoding factor", choices=(1, 2, 4), runtime=False)
    zero_offset: float = pfield(0.0, doc="angle at which the count is zero (a calibration)", unit="rad",
                                lo=-100.0, hi=100.0, runtime=False)
    direction: float = pfield(1.0, doc="count direction (a calibration: a live change would reverse the loop)",
                              choices=(1.0, -1.0), runtime=False)

    @property
    def counts_per_rad(self) -> float:
        return self.ppr * self.quadrature / (2.0 * math.pi)


@dataclass(frozen=True)
class PressureSensorParams(ParamSet):
    enabled: bool = pfield(False, doc="apply noise, range and quantization", runtime=False)
    noise_std: float = pfield(0.0, doc="standard deviation of additive Gaussian noise", unit="Pa", lo=0.0, hi=1.0e8)
    range_min: float = pfield(0.0, doc="lower end of the measuring range (4 mA; readings saturate at 3.8 mA, "
                              "NE 43)", unit="Pa", lo=-1.0e7, hi=1.0e9)
    range_max: float = pfield(2.5e7, doc="upper end of the measuring range (20 mA; readings saturate at 20.5 mA)",
                              unit="Pa", lo=-1.0e7, hi=1.0e9)
    bits: int = pfield(12, doc="ADC resolution over the range; 0 = none", lo=0, hi=32)

    def validate(self):
        if self.range_max <= self.range_min:
            raise ConfigError("range_max", f"must exceed range_min ({self.range_min})")


@dataclass(frozen=True)
class SensorParams(ParamSet):
    encoder: EncoderParams = pfield(EncoderParams(), doc="angle sensor")
    pressure: PressureSensorParams = pfield(PressureSensorParams(), doc="both pressure transmitters")
    seed: int = pfield(0, doc="seed of the noise generator", lo=0, runtime=False)


class SensorModel:
    def __init__(self, p: SensorParams):
        self.p = p
        self._rng = random.Random(p.seed)
        self._cpr = p.encoder.counts_per_rad

    def counts(self, angle: float) -> int:
        e = self.p.encoder
        return math.floor(e.direction * (angle - e.zero_offset) * self._cpr)

    def angle_from_counts(self, counts: int) -> float:
        e = self.p.encoder
        return e.direction * counts / self._cpr + e.zero_offset

    def _pressure(self, value: float) -> tuple[float, bool]:
        ps = self.p.pressure
        if not ps.enabled:
            return value, True
        v = value + (self._rng.gauss(0.0, ps.noise_std) if ps.noise_std > 0.0 else 0.0)
        if not math.isfinite(v):
            return math.nan, False
        # a 4-20 mA transmitter saturates at NAMUR NE 43's 3.8 / 20.5 mA for a pressure beyond its range
        # and the reading stays valid (as the bridge reads it: ehs_hw_bridge.calibration, fault only
        # below 3.6 or above 21 mA, which a healthy transmitter never sends): the return chamber of a
        # pump-driven EHA sits at tank pressure, the range's bottom, noise on both sides of it
        span = ps.range_max - ps.range_min
        below, above = NE43_SATURATION_MARGIN_MA
        v = min(max(v, ps.range_min - span * below / 16.0), ps.range_max + span * above / 16.0)
        valid = True
        if ps.bits > 0:
            lsb = (ps.range_max - ps.range_min) / (2 ** ps.bits - 1)
            v = ps.range_min + round((v - ps.range_min) / lsb) * lsb
        return v, valid

    def measure(self, k: int, t: float, angle: float, p1: float, p2: float) -> Measurement:
        """The sample of the true outputs.  A plant driven unstable (a non-finite angle or pressure) is
        reported as such - invalid, NaN - for the guard to reject, never as a crash of the plant."""
        ok = math.isfinite(angle)
        counts = self.counts(angle) if ok else 0
        a = (self.angle_from_counts(counts) if self.p.encoder.enabled else angle) if ok else math.nan
        q1, v1 = self._pressure(p1)
        q2, v2 = self._pressure(p2)
        return Measurement(k=k, t=t, angle=a, p1=q1, p2=q2, encoder_counts=counts,
                           angle_valid=ok, p1_valid=v1 and math.isfinite(q1), p2_valid=v2 and math.isfinite(q2))
