"""Calibrations between SI units and the bench's devices (ROS-free, no I/O).

* Devantech MD03 motor driver: command register 0 stop / 1 forward / 2 reverse and
  a speed register 0..243.  Pump speed [rad/s] -> (command, speed byte) through a
  dead band, a gain and limits; the inverse is used by the bench emulator.
* Encoder: counts -> rad is ehs_core's encoder model (``ehs_core.sensors``), the
  same one the simulator quantizes with, so sim and bench agree by construction.
* KOBOLD SEN-8700 transmitters, 4-20 mA: current -> Pa over the measuring range;
  a current outside the live-zero band (NAMUR NE 43: < 3.6 mA or > 21 mA) is a
  sensor fault (wire break, short) and the reading is flagged invalid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_core.params import ConfigError, ParamSet, pfield
from ehs_core.sensors import NE43_SATURATION_MARGIN_MA

STOP, FORWARD, REVERSE = 0, 1, 2


@dataclass(frozen=True)
class MD03Params(ParamSet):
    """The MD03's calibration: read-only while running (a live change of gain or direction would
    change the loop's sign or gain under the controller)."""
    speed_max_byte: int = pfield(243, doc="largest speed register value", lo=1, hi=255, runtime=False)
    gain: float = pfield(243.0 / 314.0, doc="speed register counts per rad/s of pump speed", unit="1/(rad/s)",
                         lo=0.0, lo_open=True, hi=255.0, runtime=False)
    offset: float = pfield(0.0, doc="speed register value that just starts the motor (friction)", lo=0.0, hi=255.0,
                           runtime=False)
    dead_band: float = pfield(0.5, doc="|pump speed| below which the motor is stopped", unit="rad/s", lo=0.0,
                              hi=1000.0, runtime=False)
    direction: float = pfield(1.0, doc="+1: positive pump speed is MD03 'forward'", choices=(1.0, -1.0),
                              runtime=False)
    acceleration: int = pfield(0, doc="MD03 acceleration register (0 = fastest)", lo=0, hi=255, runtime=False)

    def validate(self):
        if self.offset >= self.speed_max_byte:
            raise ConfigError("offset", f"must be below speed_max_byte ({self.speed_max_byte})")


def md03_command(omega: float, p: MD03Params) -> tuple[int, int, bool]:
    """Pump speed [rad/s] -> (command, speed byte, saturated).  NaN stops the motor."""
    if not math.isfinite(omega) or abs(omega) < p.dead_band:
        return STOP, 0, False
    v = p.offset + p.gain * abs(omega)
    sat = v > p.speed_max_byte
    byte = int(round(min(v, p.speed_max_byte)))
    forward = (omega > 0) == (p.direction > 0)
    return (FORWARD if forward else REVERSE), byte, sat


def md03_speed(command: int, byte: int, p: MD03Params) -> float:
    """(command, speed byte) -> the pump speed [rad/s] it asks for (inverse of md03_command)."""
    if command == STOP or byte <= p.offset:
        return 0.0
    if command not in (FORWARD, REVERSE):
        raise ValueError(f"MD03 command {command} is not 0, 1 or 2")
    w = (min(byte, p.speed_max_byte) - p.offset) / p.gain
    return w * p.direction * (1.0 if command == FORWARD else -1.0)


@dataclass(frozen=True)
class TransmitterParams(ParamSet):
    """The transmitters' calibration (read-only while running)."""
    range_min: float = pfield(0.0, doc="pressure at 4 mA", unit="Pa", lo=-1.0e7, hi=1.0e9, runtime=False)
    range_max: float = pfield(2.5e7, doc="pressure at 20 mA", unit="Pa", lo=-1.0e7, hi=1.0e9, runtime=False)
    fault_low: float = pfield(3.6, doc="below this current the loop is broken (NE 43)", unit="mA", lo=0.0, hi=4.0,
                              runtime=False)
    fault_high: float = pfield(21.0, doc="above this current the transmitter is faulty (NE 43)", unit="mA", lo=20.0,
                               hi=30.0, runtime=False)
    p1_offset: float = pfield(0.0, doc="transmitter 1's zero offset: what it reads above the true pressure "
                              "(commissioning measures it on the vented circuit; subtracted from the reading)", unit="Pa",
                              lo=-5.0e6, hi=5.0e6, runtime=False)
    p2_offset: float = pfield(0.0, doc="transmitter 2's zero offset (as p1_offset)", unit="Pa", lo=-5.0e6, hi=5.0e6,
                              runtime=False)

    def validate(self):
        if self.range_max <= self.range_min:
            raise ConfigError("range_max", f"must exceed range_min ({self.range_min})")
        if not self.fault_low < 4.0 < 20.0 < self.fault_high:
            raise ConfigError("fault_low", "the fault band must enclose 4..20 mA")


def pressure_from_current(mA: float, p: TransmitterParams) -> tuple[float, bool]:
    """4-20 mA -> (pressure [Pa], valid)."""
    if not math.isfinite(mA) or mA < p.fault_low or mA > p.fault_high:
        return math.nan, False
    return p.range_min + (mA - 4.0) / 16.0 * (p.range_max - p.range_min), True


def current_from_pressure(pa: float, p: TransmitterParams) -> float:
    """Pa -> mA (the emulator's transmitter), clipped to NE 43's 3.8-20.5 mA saturation band."""
    mA = 4.0 + 16.0 * (pa - p.range_min) / (p.range_max - p.range_min)
    below, above = NE43_SATURATION_MARGIN_MA
    return min(max(mA, 4.0 - below), 20.0 + above)
