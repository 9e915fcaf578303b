"""The I/O board's firmware logic (firmware/ehs_fw; issue 18) on CPython with a recording hardware
layer: frame bytes against the DBC (cantools, the PC's codec), the watchdogs' timing, the MD03
register writes and the ADC scaling.  The same modules run on the board under MicroPython."""
from __future__ import annotations

import ast
import random
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FW = ROOT / "firmware" / "ehs_fw"
sys.path.insert(0, str(FW))

import logic  # noqa: E402
import protocol as fwp  # noqa: E402


class Hal:
    """Records what the logic does to the hardware; the sensors are set by the test."""

    def __init__(self):
        self.counts = 0
        self.raw = (0, 0)
        self.md03 = bytearray(8)          # the MD03's registers
        self.writes: list = []            # (register, bytes)
        self.sent: list = []              # (id, bytes)

    def encoder_count(self):
        return self.counts

    def adc_read(self):
        return self.raw

    def md03_write(self, register, values):
        self.writes.append((register, bytes(values)))
        for i, v in enumerate(values):
            self.md03[register + i] = v

    def md03_read(self, register, n):
        return bytes(self.md03[register:register + n])

    def can_send(self, can_id, data):
        self.sent.append((can_id, bytes(data)))


@pytest.fixture
def codec():
    from ehs_core.files import find_config
    from ehs_hw_bridge.protocol import CanParams, Codec
    return Codec(CanParams(dbc=str(find_config("can/ehs_bench.dbc"))))


def frames(hal, can_id):
    return [d for i, d in hal.sent if i == can_id]


# ------------------------------------------------------------------ frames against the DBC
def test_the_boards_frames_are_the_dbcs_bytes(codec):
    # the fixtures of docs/can_protocol.md
    assert fwp.encode_encoder_counts(-5, 3).hex(" ") == "fb ff ff ff 03 00"
    assert fwp.encode_pressures(12000, 4000, 12_500_000, 0).hex(" ") == "e0 2e a0 0f d4 30 00 00"
    assert fwp.decode_motor_command(bytes.fromhex("FD640007")) == (1, 100, 0, 7)
    rng = random.Random(18)
    for _ in range(300):
        c, k = rng.randint(-2**31, 2**31 - 1), rng.randint(0, 65535)
        assert codec.decode(fwp.ENCODER_COUNTS, fwp.encode_encoder_counts(c, k)) == \
            ("EncoderCounts", {"Counts": c, "Sample": k})
        i1, i2 = rng.randint(0, 65535), rng.randint(0, 65535)
        p1, p2 = rng.randint(0, 65535) * 1000, rng.randint(0, 65535) * 1000
        name, v = codec.decode(fwp.PRESSURES, fwp.encode_pressures(i1, i2, p1, p2))
        assert name == "Pressures" and v["P1Current"] == pytest.approx(i1 * 1e-3) and v["P2"] == p2
        flags = [rng.random() < 0.5 for _ in range(3)]
        t, cur, cnt, seq = (rng.randint(0, 255) for _ in range(4))
        name, v = codec.decode(fwp.BOARD_STATUS, fwp.encode_board_status(*flags, t, cur, cnt, seq))
        assert name == "BoardStatus" and [v["CurrentLimit"], v["OverTemperature"], v["Busy"]] == [int(f) for f in flags]
        assert (v["Temperature"], v["MotorCurrent"], v["Counter"], v["CommandSequence"]) == \
            (t, pytest.approx(cur * 0.1), cnt, seq)
        name, v = codec.decode(fwp.HEARTBEAT_BOARD, fwp.encode_heartbeat_board(cnt, 3))
        assert v == {"Counter": cnt, "State": 3}
        # the PC's frames, as the bridge encodes them, decode on the board
        d, s, a = rng.randint(0, 2), rng.randint(0, 243), rng.randint(0, 255)
        _id, data = codec.encode("MotorCommand", {"Direction": d, "Speed": s, "Acceleration": a, "Sequence": seq})
        assert fwp.decode_motor_command(data) == (d, s, a, seq)
        assert fwp.encode_motor_command(d, s, a, seq) == data
        _id, data = codec.encode("HeartbeatPC", {"Counter": cnt, "State": 2})
        assert fwp.decode_heartbeat_pc(data) == (cnt, 2)


def test_bad_frames_are_counted_and_change_nothing():
    hal = Hal()
    b = logic.Board(hal)
    b.on_frame(fwp.HEARTBEAT_PC, bytes((0, 2)), 0)
    for data in (bytes.fromhex("FF640007"), bytes.fromhex("FDF40007"), bytes.fromhex("FD64"), b""):
        b.on_frame(fwp.MOTOR_COMMAND, data, 1000)      # direction 3, speed 244, DLC 2, DLC 0
    b.on_frame(fwp.HEARTBEAT_PC, bytes((0, 7)), 1000)  # unknown state
    assert b.bad_frames == 5 and not hal.writes and not b.running


# ------------------------------------------------------------------ the MD03
def drive(b, t, speed=100, direction=1, seq=1):
    b.on_frame(fwp.MOTOR_COMMAND, fwp.encode_motor_command(direction, speed, 0, seq), t)


def test_commands_write_the_md03_registers_speed_first_and_only_on_change():
    hal = Hal()
    b = logic.Board(hal)
    drive(b, 0)                                        # no heartbeat yet: not allowed to drive
    assert not hal.writes and not b.running
    b.on_frame(fwp.HEARTBEAT_PC, bytes((0, 2)), 0)
    drive(b, 1000, 100)
    assert hal.writes == [(logic.REG_SPEED, bytes((100, 0))), (logic.REG_COMMAND, bytes((1,)))]
    drive(b, 2000, 100, seq=2)                         # the same: no I2C traffic
    assert len(hal.writes) == 2 and b.sequence == 2
    drive(b, 3000, 120, direction=2, seq=3)            # reverse: speed, then the command re-issued
    assert hal.writes[2:] == [(logic.REG_SPEED, bytes((120, 0))), (logic.REG_COMMAND, bytes((2,)))]
    drive(b, 4000, 0, direction=0, seq=4)              # stop: speed 0, command 0 (instant stop)
    assert hal.writes[4:] == [(logic.REG_SPEED, bytes((0, 0))), (logic.REG_COMMAND, bytes((0,)))]
    assert not b.running and hal.md03[0] == 0 and hal.md03[2] == 0


# ------------------------------------------------------------------ watchdogs
def run(b, t0, t1, heartbeat_every=None, command_every=None):
    """Ticks every 1 ms from t0 to t1 [us]; heartbeats / commands every N us while given; returns the
    time of the first stop or None."""
    for t in range(t0, t1, 1000):
        if heartbeat_every and t % heartbeat_every == 0:
            b.on_frame(fwp.HEARTBEAT_PC, bytes((0, 2)), t)
        if command_every and t % command_every == 0:
            drive(b, t)
        was = b.running
        b.tick(t)
        if was and not b.running:
            return t
    return None


def started():
    hal = Hal()
    b = logic.Board(hal)
    b.on_frame(fwp.HEARTBEAT_PC, bytes((0, 2)), 0)
    drive(b, 0)
    assert b.running
    return hal, b


def test_the_board_stops_the_motor_when_the_pc_heartbeat_stops():
    _hal, b = started()
    # commands keep coming, heartbeats do not: stopped at the first sample after 200 ms
    t = run(b, 1000, 400_000, heartbeat_every=None, command_every=1000)
    assert t == 201_000 and "heartbeat" in b.stop_reason
    drive(b, 202_000)                                  # and it refuses to drive again without one
    assert not b.running


def test_the_board_stops_the_motor_when_commands_stop():
    _hal, b = started()
    t = run(b, 1000, 400_000, heartbeat_every=100_000)  # heartbeats on, no command after t = 0
    assert t == 51_000 and "MotorCommand" in b.stop_reason


def test_a_pc_fault_heartbeat_stops_at_once():
    hal, b = started()
    b.on_frame(fwp.HEARTBEAT_PC, bytes((1, fwp.PC_FAULT)), 5000)
    assert not b.running and hal.writes[-1] == (logic.REG_COMMAND, bytes((0,)))


def test_md03_over_current_latches_a_board_fault_until_the_pc_goes_idle():
    hal, b = started()
    hal.md03[logic.REG_STATUS] = logic.ST_OVER_CURRENT
    t = run(b, 1000, 200_000, heartbeat_every=100_000, command_every=1000)
    assert t == 100_000 and b.fault == "MD03 over-current"           # the 100th sample reads the status
    assert fwp.decode_heartbeat_pc(frames(hal, fwp.HEARTBEAT_BOARD)[-1])[1] == fwp.BOARD_FAULT
    drive(b, 200_000)
    assert not b.running                                             # latched
    b.on_frame(fwp.HEARTBEAT_PC, bytes((2, fwp.PC_IDLE)), 201_000)   # flags still set: stays latched
    assert b.state == fwp.BOARD_FAULT
    hal.md03[logic.REG_STATUS] = 0
    b.tick(202_000)                                                  # (not a status sample)
    b._status()                                                      # the next status read: clear
    b.on_frame(fwp.HEARTBEAT_PC, bytes((3, fwp.PC_IDLE)), 203_000)
    assert b.state == fwp.BOARD_OK
    b.on_frame(fwp.HEARTBEAT_PC, bytes((4, 2)), 204_000)
    drive(b, 205_000)
    assert b.running


# ------------------------------------------------------------------ sampling and scaling
def test_every_sample_sends_encoder_counts_then_pressures_and_status_every_100():
    hal = Hal()
    b = logic.Board(hal)
    hal.counts = -12345
    for k in range(250):
        b.tick(k * 1000)
    ids = [i for i, _ in hal.sent]
    data = [i for i in ids if i in (fwp.ENCODER_COUNTS, fwp.PRESSURES)]
    assert data == [fwp.ENCODER_COUNTS, fwp.PRESSURES] * 250
    assert ids.count(fwp.BOARD_STATUS) == 2 and ids.count(fwp.HEARTBEAT_BOARD) == 2
    enc = frames(hal, fwp.ENCODER_COUNTS)
    assert enc[0][:4] == (-12345).to_bytes(4, "little", signed=True) and enc[249][4:] == (249).to_bytes(2, "little")


@pytest.mark.parametrize("ma", [3.5, 4.0, 7.3, 12.0, 19.99, 20.0, 21.5])
def test_adc_counts_to_loop_current(ma):
    cfg = logic.Config()
    volts = ma * 1e-3 * cfg.shunt_mohm * 1e-3
    raw = round(volts / (cfg.adc_vref_uv * 1e-6) * cfg.adc_full_scale)
    lsb_ua = cfg.adc_vref_uv / cfg.adc_full_scale / (cfg.shunt_mohm * 1e-3)      # one count [uA]
    assert abs(logic.adc_to_ua(raw, cfg) - ma * 1000) <= lsb_ua
    assert logic.ua_to_pa(4000, cfg) == cfg.p_min_pa and logic.ua_to_pa(20000, cfg) == cfg.p_max_pa


def test_unknown_board_settings_are_refused():
    with pytest.raises(AttributeError, match="unknown board setting: shunt"):
        logic.Config(shunt=150)


# ------------------------------------------------------------------ MicroPython
ALLOWED = {"struct", "time", "micropython", "pyb", "machine", "protocol", "logic", "hal_pyb", "config"}


@pytest.mark.parametrize("name", sorted(p.name for p in FW.glob("*.py")))
def test_the_firmware_imports_only_what_micropython_has(name):
    tree = ast.parse((FW / name).read_text())
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert mods <= ALLOWED, mods - ALLOWED
    # no syntax MicroPython lacks: annotations, dataclasses, f-strings with '=' specifiers
    assert not any(isinstance(n, (ast.AnnAssign,)) for n in ast.walk(tree))
    if name in ("logic.py", "protocol.py"):
        assert not ({"pyb", "machine"} & mods), "the logic stays hardware-free"
