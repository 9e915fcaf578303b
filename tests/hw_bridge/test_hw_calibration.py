"""Bench calibrations: MD03 speed mapping and 4-20 mA transmitters."""
import math

import pytest

from ehs_core.params import ConfigError
from ehs_core.sensors import EncoderParams, PressureSensorParams, SensorModel, SensorParams
from ehs_hw_bridge.calibration import (FORWARD, REVERSE, STOP, MD03Params, TransmitterParams,
                                       current_from_pressure, md03_command, md03_speed, pressure_from_current)


def test_md03_dead_band_direction_and_saturation():
    p = MD03Params(gain=1.0, offset=10.0, dead_band=0.5, speed_max_byte=243)
    assert md03_command(0.2, p) == (STOP, 0, False)
    assert md03_command(100.0, p) == (FORWARD, 110, False)
    assert md03_command(-100.0, p) == (REVERSE, 110, False)
    assert md03_command(1000.0, p) == (FORWARD, 243, True)
    assert md03_command(math.nan, p) == (STOP, 0, False)
    assert md03_command(100.0, MD03Params(gain=1.0, direction=-1.0))[0] == REVERSE


def test_md03_inverse():
    p = MD03Params()
    for w in (-250.0, -30.0, 12.0, 300.0):
        cmd, byte, _ = md03_command(w, p)
        assert md03_speed(cmd, byte, p) == pytest.approx(w, abs=0.5 / p.gain)
    with pytest.raises(ValueError):
        md03_speed(7, 100, p)


def test_transmitter_scaling_and_faults():
    p = TransmitterParams(range_min=0.0, range_max=2.5e7)
    assert pressure_from_current(4.0, p) == (0.0, True)
    assert pressure_from_current(20.0, p) == (2.5e7, True)
    assert pressure_from_current(12.0, p)[0] == pytest.approx(1.25e7)
    assert pressure_from_current(2.0, p)[1] is False          # wire break
    assert pressure_from_current(22.0, p)[1] is False         # short / fault current
    assert current_from_pressure(1.25e7, p) == pytest.approx(12.0)
    assert current_from_pressure(-1e9, p) == 3.8


def test_encoder_counts_to_rad_is_the_simulator_model():
    s = SensorModel(SensorParams(encoder=EncoderParams(enabled=True, zero_offset=0.1, direction=-1.0)))
    assert s.counts(0.1) == 0
    assert s.angle_from_counts(-20000) == pytest.approx(0.1 + 2 * math.pi)     # one revolution, x4 decoding
    assert s.angle_from_counts(s.counts(0.5)) == pytest.approx(0.5, abs=2 * math.pi / 20000)


def test_the_simulated_transmitter_reads_as_the_bridge_reads_a_real_one():
    """A chamber at tank pressure (the range's bottom) or beyond the range: the simulator's reading is the
    bridge's reading of the current a real transmitter sends (NE 43 saturation at 3.8 / 20.5 mA, still
    valid).  The simulator used to flag anything below 4 mA invalid, so the guard held a pump-driven EHA
    safe for 98 % of Ch. 7 case 1 (its return chamber at 0 Pa gauge)."""
    tp = TransmitterParams(range_min=0.0, range_max=2.5e7)
    s = SensorModel(SensorParams(pressure=PressureSensorParams(enabled=True, bits=0)))
    for pa in (-5.0e5, -1.0, 0.0, 3.0e6, 2.5e7, 2.6e7, 4.0e7):
        m = s.measure(0, 0.0, 0.0, pa, pa)
        want, ok = pressure_from_current(current_from_pressure(pa, tp), tp)
        assert ok and m.p1_valid and m.p1 == pytest.approx(want, abs=1e-6)
    nan = s.measure(0, 0.0, 0.0, math.nan, 0.0)
    assert not nan.p1_valid and nan.p2_valid


def test_bad_calibrations():
    with pytest.raises(ConfigError, match="offset"):
        MD03Params(offset=300.0)
    with pytest.raises(ConfigError, match="range_max"):
        TransmitterParams(range_min=1e6, range_max=0.0)
