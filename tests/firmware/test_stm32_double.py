"""hal_pyb.py and main.py against a test double of MicroPython's stm32 port (issue 28).

tests/firmware/stm32_double.py follows the port's C source (micropython/micropython at 1c3c201149f3,
the v1.29.0 port: pyb_can.c, timer.c, pin.c, adc.c, machine_i2c.c, machine_wdt.c, py/objlist.c,
py/scheduler.c; its docstring names each check).  It rejects 7ac98a3's hardware layer - the CAN bit
timing that the port cannot find, and recv's 4-entry list - and runs today's main.py: the boot stop,
the motor power output, an I2C failure, a hung main loop that the watchdog resets, samples that come
late.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import stm32_double as d  # noqa: E402

FW = HERE.parents[1] / "firmware"
OLD_HAL = HERE / "data" / "hal_pyb_7ac98a3.py"


def load_hal(world, path: Path):
    """A hardware-layer module from ``path`` with the double's pyb / machine importable."""
    mods = d.build(world)
    with d.modules_installed(mods):
        spec = importlib.util.spec_from_file_location("hal_under_test", path)
        m = importlib.util.module_from_spec(spec)
        m.memoryview = d.MPMemoryview
        spec.loader.exec_module(m)
    return m, mods


def with_modules(mods, fn):
    with d.modules_installed(mods):
        return fn()


# ------------------------------------------------------------------------------ the port's own checks
def test_the_double_refuses_7ac98a3s_can_bit_timing():
    """pyb.CAN(1, pyb.CAN.NORMAL, baudrate=1000000) on a 42-MHz APB1: pyb_can_get_bit_timing finds no
    timing at the default 75 % sample point and raises ValueError - the board never started."""
    w = d.World()
    m, mods = load_hal(w, OLD_HAL)
    with pytest.raises(ValueError, match="couldn't match baudrate 1000000 and sample point 75"):
        with_modules(mods, m.PybHal)


def test_the_double_refuses_7ac98a3s_four_entry_recv_list(tmp_path):
    """With the bit timing mended, 7ac98a3's can_poll passes CAN.recv a list of 4 entries; the port wants
    5 (mp_obj_list_optional_arg(list, 5)): ValueError at the first frame."""
    src = OLD_HAL.read_text()
    old = "pyb.CAN(1, pyb.CAN.NORMAL, baudrate=bitrate)"
    assert old in src
    f = tmp_path / "hal_timing_mended.py"
    f.write_text(src.replace(old, "pyb.CAN(1, pyb.CAN.NORMAL, prescaler=2, sjw=1, bs1=15, bs2=5)"))
    w = d.World()
    m, mods = load_hal(w, f)
    hal = with_modules(mods, m.PybHal)
    w.rx.append((0x070, bytes((1, 2))))
    with pytest.raises(ValueError, match="5 entries"):
        hal.can_poll()


def test_the_doubles_bit_timing_search_is_the_ports():
    """The search that refuses 1 Mbit/s at 75 % finds the port's own answers where they exist."""
    w = d.World()
    pyb = d.build(w)["pyb"]
    pyb.CAN(1, pyb.CAN.NORMAL, baudrate=500000)                  # 42 MHz / (7 x 12 tq), 9/12 = 75 %
    assert w.can_bitrate == 500000 and w.can_sample_point == pytest.approx(0.75)
    pyb.CAN(1, pyb.CAN.NORMAL, baudrate=1000000, sample_point=76)
    assert w.can_bitrate == 1000000 and w.can_sample_point == pytest.approx(16 / 21)
    with pytest.raises(ValueError, match="outside 1..16"):
        pyb.CAN(1, pyb.CAN.NORMAL, prescaler=2, bs1=17, bs2=4)   # can_init would truncate bs1 to 1


def test_todays_hal_starts_at_1_mbit_and_receives_into_its_buffer():
    w = d.World()
    m, mods = load_hal(w, FW / "ehs_fw" / "hal_pyb.py")
    hal = with_modules(mods, m.PybHal)
    assert w.can_bitrate == 1_000_000 and w.can_sample_point == pytest.approx(16 / 21)
    assert w.pins["Y1"] == 0                                        # the motor power output driven open
    w.rx += [(0x180, bytes(6)), (0x070, bytes((5, 2))), (0x100, bytes.fromhex("fd640007"))]
    got = []
    while (i := hal.recv()) >= 0:
        got.append((i, bytes(hal.rx), len(hal.rx)))
    assert got == [(0x070, bytes((5, 2)), 2), (0x100, bytes.fromhex("fd640007"), 4)]   # 0x180 filtered out
    assert hal.vdda_mv() == 3300
    w.vrefint_raw = 1651                                            # the supply sagged to 3.0 V
    assert hal.vdda_mv() == 3000


# ----------------------------------------------------------------------------------------- main.py
def hb(state, counter=0):
    return (0x070, bytes((counter & 0xFF, state)))


def cmd(direction, speed, seq):
    return (0x100, bytes((0xFC | direction, speed, 0, seq & 0xFF)))


def test_main_stops_the_md03_first_at_boot_and_opens_the_motor_power():
    w = d.World()
    w.md03.regs[0], w.md03.regs[2] = 1, 200            # the MD03 still drives: the board was reset mid-run
    w.reset_cause = 3
    r = d.run_main(w, FW, 20_000)
    assert r["ended"] == "time"
    first = w.md03.writes[0]
    assert first[1:] == (0, b"\x00"), w.md03.writes[:3]            # command 0, the instant stop, first
    assert first[0] < 1000                                          # before the first sample
    assert w.md03.writes[1][1:] == (2, b"\x00\x00")
    assert not w.md03.driving and w.pins["Y1"] == 0
    hbs = [b for _t, i, b in w.sent if i == 0x071]
    assert hbs[0][1] == 0 and hbs[0][2] | hbs[0][3] << 8 == w.rng & 0xFFFF and hbs[0][4] == 3   # state init, cause


def active_pc(w, speed=120):
    """The PC, as main.py sees it: a HeartbeatPC (State 2) every 50 ms, the first one after a State 1 (idle:
    the bridge's answer to the board's boot, ehs_hw_bridge.core.boot_ack), and a MotorCommand every ms."""
    def each_ms(t):
        k = t // 1000
        if k == 1:
            w.rx.append(hb(1, k))
        if k % 50 == 1:
            w.rx.append(hb(2, k))
        w.rx.append(cmd(1, speed, k))
    w.each_ms = each_ms


def test_main_drives_for_an_active_pc_and_an_i2c_failure_opens_the_power_within_a_sample():
    w = d.World()
    active_pc(w)
    r = d.run_main(w, FW, 20_000)
    assert r["ended"] == "time" and w.pins["Y1"] == 1 and w.md03.driving, w.md03.writes
    assert w.md03.regs[2] == 120
    board = r["globals"]["board"]
    assert board.running and board.power
    # the MD03's I2C wire comes loose while the command holds (nothing to write): main.py goes on
    w.md03.nack = True
    t_fail = w.t_us
    w.limit_us = t_fail + 10_000
    with pytest.raises(d.TimeUp):
        while True:
            w.wait_for_interrupt()
    assert w.pins["Y1"] == 0 and board.fault == 3 and not board.running
    power_open = [t for t, lvl in w.power_log if lvl == 0 and t >= t_fail]
    assert power_open and power_open[0] - t_fail <= 1000, (power_open, t_fail)      # within one sample
    st = [b for _t, i, b in w.sent if i == 0x182][-1]
    assert st[5] == 3 and st[6] >= 1 and not st[0] & 0x08          # Fault I2C, counted, power off


def test_a_hung_main_loop_is_reset_by_the_watchdog_and_the_boot_stops_the_motor():
    """The main loop hangs (a Python-level loop that never returns; the samples still run as scheduled
    callbacks, but nobody feeds machine.WDT): the IWDG resets the board within its 50 ms (nominal LSI),
    the outputs fall open, and the boot path writes the MD03's stop."""
    w = d.World()
    active_pc(w, speed=150)
    r = d.run_main(w, FW, 10_000)
    assert w.md03.driving
    board = r["globals"]["board"]
    w.each_ms = None                   # (the PC goes on, but the hung loop takes no frames)
    # the hang: the main loop stuck in a busy Python loop (pyb.delay-like: scheduled callbacks run)
    t_hang = w.t_us
    with pytest.raises(d.BoardReset) as e:
        w.advance(1_000_000, busy=True)
    assert e.value.cause == 3 and e.value.at_us - t_hang <= 100_000, e.value.at_us - t_hang
    assert board.sample > 0                                         # the samples ran on during the hang
    w.reset_cause = e.value.cause
    w.mcu_reset()
    assert w.md03.driving                                           # the MD03 holds the command over the reset
    t_reset = w.t_us
    r2 = d.run_main(w, FW, t_reset + 5_000)                         # the board boots again: main.py
    assert r2["ended"] == "time"
    stops = [x for x in w.md03.writes if x[0] >= t_reset and x[1:] == (0, b"\x00")]
    assert stops and stops[0][0] - t_reset < 1000 and not w.md03.driving
    hb0 = [b for t, i, b in w.sent if i == 0x071 and t >= t_reset][0]
    assert hb0[4] == 3 and hb0[2] | hb0[3] << 8 == w.rng & 0xFFFF   # reset cause: watchdog


def test_a_sample_due_while_the_last_still_runs_is_counted_not_stacked():
    """Samples that take longer than the period (here each of the two ADC reads takes 2.5 ms) overrun:
    the timer interrupt counts each sample that comes due while the last is queued or running
    (BoardStatus.LateSamples) instead of queueing it, so the schedule queue never holds more than one
    sample (7ac98a3 queued up to the port's 8)."""
    w = d.World()
    w.rx.append(hb(1))
    depth = []
    orig = w.run_scheduled

    def watch():
        depth.append(len(w.scheduled))
        orig()
    w.run_scheduled = watch

    def each_ms(t):
        if t >= 20_000:
            w.adc_delay_us = 2500
    w.each_ms = each_ms
    r = d.run_main(w, FW, 80_000)
    assert r["ended"] == "time"
    board = r["globals"]["board"]
    assert board.late >= 40 and max(depth) <= 1, (board.late, max(depth))
