# The firmware's own test cases: protocol.py and logic.py against a recording hardware layer.
#
# Written for MicroPython and CPython alike (no pytest, no CPython-only syntax or modules): the real
# MicroPython interpreter runs this file (tests/firmware/test_firmware_micropython.py: the official
# WebAssembly port under node, as ./ehs setup installs it), and CPython runs it too (the same test).
#
#     run(verbose) -> (passed, failed)      every test_* function; prints "PASS name" / "FAIL name: why"
import sys

from ehs_fw import logic, protocol as fwp
from ehs_fw.logic import Board, Config

MICROPYTHON = sys.implementation.name == "micropython"


class Hal:
    """Records what the logic does to the hardware; the sensors and the faults are set by the test."""

    def __init__(self):
        self.counts = 0
        self.raw = [0, 0]
        self.vdda = 3300
        self.md03 = bytearray(8)           # the MD03's registers
        self.writes = []                   # (register, bytes)
        self.sent = []                     # (id, bytes)
        self.power = None                  # the motor power output (None: never driven)
        self.power_log = []
        self.estop = False
        self.i2c_fail = False
        self.edges = 0
        self.idx = 0

    def encoder_count(self):
        return self.counts

    def index_edges(self):
        return self.edges

    def index_count(self):
        return self.idx

    def adc1(self):
        return self.raw[0]

    def adc2(self):
        return self.raw[1]

    def vdda_mv(self):
        return self.vdda

    def md03_write(self, register, buf):
        if self.i2c_fail:
            raise OSError(19)              # ENODEV: no ACK, as the stm32 port's I2C raises it
        self.writes.append((register, bytes(buf)))
        for i in range(len(buf)):
            if register + i != logic.REG_STATUS:
                self.md03[register + i] = buf[i]

    def md03_read_into(self, register, buf):
        if self.i2c_fail:
            raise OSError(110)             # ETIMEDOUT (MP_ETIMEDOUT)
        for i in range(len(buf)):
            buf[i] = self.md03[register + i]

    def can_send(self, can_id, buf):
        self.sent.append((can_id, bytes(buf)))

    def motor_power(self, on):
        self.power = on
        self.power_log.append(on)

    def estop_open(self):
        return self.estop


class QuietHal(Hal):
    """A hardware layer that does nothing and allocates nothing once built (the heap-lock test of the
    sample, and tools/tick_cost.py: the logic's own cost, the bus's not included)."""

    def __init__(self):
        Hal.__init__(self)
        self.n_sent = 0
        self.n_writes = 0

    def md03_write(self, register, buf):
        self.n_writes += 1

    def md03_read_into(self, register, buf):
        pass

    def can_send(self, can_id, buf):
        self.n_sent += 1

    def motor_power(self, on):
        self.power = on


def sent(hal, can_id):
    return [d for i, d in hal.sent if i == can_id]


def hb(b, state, t):
    b.on_frame(fwp.HEARTBEAT_PC, bytes((0, state)), 2, t)


def drive(b, t, speed=100, direction=1, seq=1):
    b.on_frame(fwp.MOTOR_COMMAND, fwp.encode_motor_command(direction, speed, 0, seq), 4, t)


def booted(hal=None, cfg=None):
    hal = hal or Hal()
    b = Board(hal, cfg, boot_id=0xBEEF, reset_cause=fwp.RESET_WDT)
    b.boot(0)
    return hal, b


def greeted(hal=None, cfg=None, t=0):
    """A booted board that the PC has said idle to (State 1: the PC has heard its boot)."""
    hal, b = booted(hal, cfg)
    hb(b, fwp.PC_IDLE, t)
    return hal, b


def started():
    """A booted board, the PC idle then active, the motor turning."""
    hal, b = greeted()
    hb(b, fwp.PC_ACTIVE, 0)
    drive(b, 0)
    assert b.running and hal.power, (b.running, hal.power)
    return hal, b


def run_ticks(b, t0, t1, heartbeat_every=0, command_every=0, state=fwp.PC_ACTIVE):
    """Ticks every 1 ms from t0 to t1 [us]; heartbeats / commands every N us while given; the time of
    the first stop of a running motor, or None."""
    t = t0
    while t < t1:
        if heartbeat_every and t % heartbeat_every == 0:
            hb(b, state, t)
        if command_every and t % command_every == 0:
            drive(b, t)
        was = b.running
        b.tick(t)
        if was and not b.running:
            return t
        t += 1000
    return None


def settle(b, t, n=3):
    """``n`` more samples from ``t``: the board's own frames waiting in its outbox go out (one a sample)."""
    for i in range(n):
        b.tick(t + i * 1000)


def status_of(hal):
    return sent(hal, fwp.BOARD_STATUS)[-1]


def heartbeat_of(hal):
    return sent(hal, fwp.HEARTBEAT_BOARD)[-1]


# ---------------------------------------------------------------------------------------- frames
def test_frames_are_the_protocols_bytes():
    fr = fwp.Frames()
    assert bytes(fr.encode_encoder_counts(-5, 3)) == bytes.fromhex("fbffffff0300")
    assert bytes(fr.encode_encoder_counts(2 ** 31 - 1, 65535 + 7)) == bytes.fromhex("ffffff7f0600")
    assert bytes(fr.encode_pressures(12000, 4000, 12500, 0)) == bytes.fromhex("e02ea00fd4300000")
    assert bytes(fr.encode_pressures(-3, 70000, 0, 1 << 20)) == bytes.fromhex("0000ffff0000ffff")
    assert bytes(fr.encode_heartbeat_board(7, fwp.BOARD_FAULT, 0xBEEF, fwp.RESET_WDT)) == \
        bytes.fromhex("0703efbe03")
    assert bytes(fr.encode_board_status(fwp.FLAG_MOTOR_POWER | fwp.FLAG_CURRENT_LIMIT, 41, 300, 9, 200,
                                        fwp.FAULT_I2C, 257, 3)) == bytes.fromhex("e929ff09c8030103")
    assert bytes(fr.encode_encoder_index(-20000, 2)) == bytes.fromhex("e0b1ffff0200")


def test_decoders_refuse_bad_frames():
    assert fwp.decode_motor_command(bytes.fromhex("FD640007"), 4) == (1 << 24) | (100 << 16) | 7
    for data in (bytes.fromhex("FF640007"), bytes.fromhex("FDF40007")):      # direction 3, speed 244
        assert fwp.decode_motor_command(data, 4) == fwp.BAD
    assert fwp.decode_motor_command(bytes.fromhex("FD64000700"), 3) == fwp.BAD      # DLC 3
    assert fwp.decode_heartbeat_pc(bytes((0, 2)), 2) == 2
    assert fwp.decode_heartbeat_pc(bytes((0, 4)), 2) == fwp.BAD
    assert fwp.decode_heartbeat_pc(bytes((0, 2, 0)), 3) == fwp.BAD


def test_bad_frames_are_counted_and_change_nothing():
    hal, b = greeted()
    hb(b, fwp.PC_ACTIVE, 0)
    n = len(hal.writes)
    for data in (bytes.fromhex("FF640007"), bytes.fromhex("FDF40007"), bytes.fromhex("FD64"), b""):
        b.on_frame(fwp.MOTOR_COMMAND, data, len(data), 1000)
    b.on_frame(fwp.HEARTBEAT_PC, bytes((0, 7)), 2, 1000)
    assert b.bad_frames == 5 and len(hal.writes) == n and not b.running


# ------------------------------------------------------------------------------------------ boot
def test_boot_stops_the_md03_first_and_announces_itself():
    hal = Hal()
    hal.md03[logic.REG_COMMAND], hal.md03[logic.REG_SPEED] = 1, 200    # the MD03 still drives (a reset)
    b = Board(hal, None, boot_id=0x1234, reset_cause=fwp.RESET_WDT)
    b.boot(0)
    assert hal.writes[0] == (logic.REG_COMMAND, bytes((0,))), hal.writes    # the instant stop first
    assert hal.writes[1] == (logic.REG_SPEED, bytes((0, 0)))
    assert hal.md03[logic.REG_COMMAND] == 0 and hal.md03[logic.REG_SPEED] == 0
    assert hal.power is False and not b.running
    assert not hal.sent                                 # the frames wait for the samples (the outbox)
    b.tick(0)
    b.tick(1000)
    ids = [i for i, _d in hal.sent]
    # HeartbeatBoard first while the board waits for the PC (its boot id is what the PC answers), then BoardStatus
    assert ids == [fwp.HEARTBEAT_BOARD, fwp.ENCODER_COUNTS, fwp.PRESSURES,
                   fwp.BOARD_STATUS, fwp.ENCODER_COUNTS, fwp.PRESSURES], ids
    h = heartbeat_of(hal)
    assert h[1] == fwp.BOARD_INIT and h[2] | (h[3] << 8) == 0x1234 and h[4] == fwp.RESET_WDT


def test_the_board_tells_the_pc_at_once_when_it_hears_it():
    hal, b = booted()
    hb(b, fwp.PC_IDLE, 1000)
    b.tick(1000)                                        # the next samples say so, ahead of their own frames
    b.tick(2000)
    assert b.state == fwp.BOARD_OK and heartbeat_of(hal)[1] == fwp.BOARD_OK
    assert [i for i, _d in hal.sent[-6:]] == [fwp.BOARD_STATUS, fwp.ENCODER_COUNTS, fwp.PRESSURES,
                                             fwp.HEARTBEAT_BOARD, fwp.ENCODER_COUNTS, fwp.PRESSURES]
    assert hal.power is False                           # idle: the power stays open


def test_after_a_boot_the_board_drives_only_once_the_pc_has_said_idle():
    hal, b = booted()
    hb(b, fwp.PC_ACTIVE, 0)                             # a PC that has not heard this boot: still 'active'
    drive(b, 0)
    settle(b, 1000, 2)
    assert b.state == fwp.BOARD_INIT and heartbeat_of(hal)[1] == fwp.BOARD_INIT     # it says so
    assert not b.running and hal.power is False and hal.md03[logic.REG_COMMAND] == 0
    hb(b, fwp.PC_IDLE, 4000)                            # the PC has judged the boot: idle, then active
    assert b.state == fwp.BOARD_OK and hal.power is False
    hb(b, fwp.PC_ACTIVE, 5000)
    drive(b, 5000)
    assert b.running and hal.power is True and hal.md03[logic.REG_COMMAND] == 1


def test_a_reset_while_driving_is_not_driven_on_by_the_pcs_commands_in_flight():
    hal, b = started()                                  # the MD03 drives
    assert hal.md03[logic.REG_COMMAND] == 1 and hal.md03[logic.REG_SPEED] == 100
    b = Board(hal, None, boot_id=0xCAFE, reset_cause=fwp.RESET_HARD)   # a reset: the MD03 still holds its command
    b.boot(10000)
    assert hal.md03[logic.REG_COMMAND] == 0 and hal.power is False       # the boot's stop
    t = 10000
    for k in range(30):                                 # the PC, not yet aware: heartbeats and drive commands
        t += 1000
        if k % 10 == 0:
            hb(b, fwp.PC_ACTIVE, t)
        drive(b, t, seq=k & 0xFF)
        b.tick(t)
    assert not b.running and hal.power is False and hal.md03[logic.REG_COMMAND] == 0, \
        (b.running, hal.power, hal.md03[logic.REG_COMMAND])
    assert b.state == fwp.BOARD_INIT and b.fault == fwp.FAULT_NONE


# ------------------------------------------------------------------------------ driving the MD03
def test_drive_needs_an_active_pc_and_writes_speed_first_only_on_change():
    hal, b = booted()
    drive(b, 0)                                         # no heartbeat yet: not allowed to drive
    hb(b, fwp.PC_IDLE, 0)
    drive(b, 500)                                       # idle: still not
    assert not b.running and hal.power is False
    hb(b, fwp.PC_ACTIVE, 1000)
    assert hal.power is True
    n = len(hal.writes)
    drive(b, 1000, 100)
    assert hal.writes[n:] == [(logic.REG_SPEED, bytes((100, 0))), (logic.REG_COMMAND, bytes((1,)))]
    drive(b, 2000, 100, seq=2)                          # the same: no I2C traffic
    assert len(hal.writes) == n + 2 and b.sequence == 2
    drive(b, 3000, 120, direction=2, seq=3)             # reverse: speed, then the command re-issued
    assert hal.writes[n + 2:] == [(logic.REG_SPEED, bytes((120, 0))), (logic.REG_COMMAND, bytes((2,)))]
    drive(b, 4000, 0, direction=0, seq=4)               # stop: command 0 (the instant stop), then speed 0
    assert hal.writes[n + 4:] == [(logic.REG_COMMAND, bytes((0,))), (logic.REG_SPEED, bytes((0, 0)))]
    assert not b.running and hal.md03[0] == 0 and hal.md03[2] == 0


def test_a_pc_stop_frame_always_reaches_the_md03():
    hal, b = greeted()
    hb(b, fwp.PC_ACTIVE, 0)
    hal.md03[logic.REG_COMMAND], hal.md03[logic.REG_SPEED] = 1, 90     # (held from before a reset)
    n = len(hal.writes)
    drive(b, 1000, 0, direction=0)                      # not running, no reason: written all the same
    assert hal.writes[n:] == [(logic.REG_COMMAND, bytes((0,))), (logic.REG_SPEED, bytes((0, 0)))]
    assert hal.md03[logic.REG_COMMAND] == 0


def test_while_stopped_the_stop_is_said_again_every_status_period():
    hal, b = booted()
    hb(b, fwp.PC_IDLE, 0)
    n = len(hal.writes)
    for k in range(1, 301):
        b.tick(k * 1000)
    stops = [w for w in hal.writes[n:] if w == (logic.REG_COMMAND, bytes((0,)))]
    assert len(stops) == 3, hal.writes[n:]


# ------------------------------------------------------------------------------------- watchdogs
def test_no_pc_heartbeat_stops_the_motor_opens_the_power_and_latches():
    hal, b = started()
    t = run_ticks(b, 1000, 400000, heartbeat_every=0, command_every=1000)
    assert t == 201000, t
    assert b.fault == fwp.FAULT_PC_HEARTBEAT and b.state == fwp.BOARD_FAULT and hal.power is False
    settle(b, t + 1000)
    assert heartbeat_of(hal)[1] == fwp.BOARD_FAULT and status_of(hal)[5] == fwp.FAULT_PC_HEARTBEAT
    drive(b, 202000)                                    # and it refuses to drive again
    assert not b.running


def test_no_motor_command_stops_the_motor():
    hal, b = started()
    t = run_ticks(b, 1000, 400000, heartbeat_every=100000)    # heartbeats on, no command after t = 0
    assert t == 51000 and b.fault == fwp.FAULT_COMMAND_TIMEOUT and hal.power is False, (t, b.fault)


def test_a_pc_fault_heartbeat_stops_at_once_without_a_board_fault():
    hal, b = started()
    hb(b, fwp.PC_FAULT, 5000)
    assert not b.running and hal.power is False and hal.writes[-2] == (logic.REG_COMMAND, bytes((0,)))
    assert b.state == fwp.BOARD_OK                      # the PC's fault, not the board's


def test_the_watchdogs_hold_across_the_tick_clocks_wrap():
    t0 = logic.TICKS_MASK - 50000                       # 50 ms before ticks_us wraps to 0
    hal, b = greeted(t=t0)
    hb(b, fwp.PC_ACTIVE, t0)
    drive(b, t0)
    assert b.running
    t, stopped = t0, None
    while stopped is None and t < t0 + 400000:
        t += 1000
        if (t - t0) % 1000 == 0:
            drive(b, t & logic.TICKS_MASK)              # commands on, the heartbeat stops
        was = b.running
        b.tick(t & logic.TICKS_MASK)
        if was and not b.running:
            stopped = t - t0
    assert stopped == 201000 and b.fault == fwp.FAULT_PC_HEARTBEAT, (stopped, b.fault)


def test_the_pc_going_idle_stops_the_motor_and_opens_the_power():
    hal, b = started()
    hb(b, fwp.PC_IDLE, 2000)
    assert not b.running and hal.power is False and b.state == fwp.BOARD_OK


# ----------------------------------------------------------------------- MD03 limiter flags
def test_a_brief_current_limit_is_reported_not_latched():
    hal, b = started()
    hal.md03[logic.REG_STATUS] = logic.ST_CURRENT_LIMIT          # a start at full acceleration
    assert run_ticks(b, 1000, 500000, heartbeat_every=100000, command_every=1000) is None
    settle(b, 500000)
    assert status_of(hal)[0] & fwp.FLAG_CURRENT_LIMIT and b.state == fwp.BOARD_OK
    hal.md03[logic.REG_STATUS] = 0
    assert run_ticks(b, 500000, 1500000, heartbeat_every=100000, command_every=1000) is None


def test_a_held_current_limit_latches_and_rearms_through_idle_once_clear():
    hal, b = started()
    hal.md03[logic.REG_STATUS] = logic.ST_CURRENT_LIMIT          # a blocked pump
    t = run_ticks(b, 1000, 3000000, heartbeat_every=100000, command_every=1000)
    # read at every status sample (100 ms): first seen at 100 ms, held 1 s at 1100 ms
    assert t == 1100000 and b.fault == fwp.FAULT_CURRENT_LIMIT, (t, b.fault)
    settle(b, t + 1000)
    assert hal.power is False and status_of(hal)[5] == fwp.FAULT_CURRENT_LIMIT
    hb(b, fwp.PC_IDLE, t + 1000)                                 # still limiting: stays latched
    assert b.state == fwp.BOARD_FAULT
    hal.md03[logic.REG_STATUS] = 0
    for k in range(1, 101):                                      # the next status read sees it clear
        b.tick(t + k * 1000)
    hb(b, fwp.PC_ACTIVE, t + 101000)                             # active is not the re-arm path
    assert b.state == fwp.BOARD_FAULT
    hb(b, fwp.PC_IDLE, t + 102000)
    assert b.state == fwp.BOARD_OK and b.fault == fwp.FAULT_NONE
    hb(b, fwp.PC_ACTIVE, t + 103000)
    drive(b, t + 104000)
    assert b.running and hal.power is True


def test_a_held_over_temperature_latches():
    hal, b = started()
    hal.md03[logic.REG_STATUS] = logic.ST_OVER_TEMPERATURE
    t = run_ticks(b, 1000, 2000000, heartbeat_every=100000, command_every=1000)
    assert t == 400000 and b.fault == fwp.FAULT_OVER_TEMPERATURE, (t, b.fault)


# -------------------------------------------------------------------------------------- I2C faults
def test_an_i2c_error_while_driving_opens_the_power_at_once_and_latches():
    hal, b = started()
    hal.i2c_fail = True
    drive(b, 1000, 150, seq=2)                          # the speed write fails
    assert hal.power is False and b.fault == fwp.FAULT_I2C and b.state == fwp.BOARD_FAULT
    assert not b.running and b.i2c_errors >= 1
    settle(b, 1000)
    st = status_of(hal)
    assert st[5] == fwp.FAULT_I2C and 1 <= st[6] <= b.i2c_errors and not st[0] & fwp.FLAG_MOTOR_POWER
    hb(b, fwp.PC_IDLE, 2000)                            # the bus still fails: stays latched
    assert b.state == fwp.BOARD_FAULT
    hal.i2c_fail = False
    hb(b, fwp.PC_IDLE, 3000)                            # the stop goes through: re-armed
    assert b.state == fwp.BOARD_OK and hal.md03[logic.REG_COMMAND] == 0


def test_an_i2c_failure_shows_within_one_sample_while_the_command_holds():
    hal, b = started()
    for k in range(1, 20):                              # the same command: no write is due
        drive(b, k * 1000)
        b.tick(k * 1000)
    assert b.running and b.state == fwp.BOARD_OK
    hal.i2c_fail = True
    drive(b, 20000)                                     # unchanged: nothing to write
    b.tick(20000)                                       # the sample asks the MD03 its status: no answer
    assert b.fault == fwp.FAULT_I2C and hal.power is False and not b.running


def test_an_i2c_error_on_the_status_read_latches():
    hal, b = booted()
    hb(b, fwp.PC_IDLE, 0)
    hal.i2c_fail = True
    for k in range(1, 101):
        b.tick(k * 1000)
    assert b.fault == fwp.FAULT_I2C and hal.power is False


def test_an_i2c_error_at_boot_keeps_the_power_open():
    hal = Hal()
    hal.i2c_fail = True
    b = Board(hal)
    b.boot(0)                                           # the stop cannot be written
    assert b.i2c_errors == 1 and hal.power is False and b.fault == fwp.FAULT_I2C
    settle(b, 0, 2)
    assert heartbeat_of(hal)[1] == fwp.BOARD_FAULT and status_of(hal)[5] == fwp.FAULT_I2C
    hb(b, fwp.PC_ACTIVE, 1000)
    drive(b, 1000)
    assert hal.power is False and not b.running


def test_the_first_fault_is_kept():
    hal, b = started()
    hal.estop = True
    b.tick(1000)
    hal.i2c_fail = True
    drive(b, 2000, 150)
    b.tick(2000)
    assert b.fault == fwp.FAULT_ESTOP, b.fault


# ------------------------------------------------------------------------------ e-stop, index, etc.
def test_the_hardwired_estop_latches_and_rearms_only_when_closed():
    hal, b = started()
    hal.estop = True
    b.tick(1000)
    assert b.fault == fwp.FAULT_ESTOP and hal.power is False and not b.running
    settle(b, 2000)
    assert status_of(hal)[0] & fwp.FLAG_ESTOP_OPEN
    hb(b, fwp.PC_IDLE, 2000)
    assert b.state == fwp.BOARD_FAULT
    hal.estop = False
    hb(b, fwp.PC_IDLE, 3000)
    assert b.state == fwp.BOARD_OK


def test_an_index_edge_is_sent_with_its_latched_count():
    hal, b = booted()
    settle(b, 0)
    assert not sent(hal, fwp.ENCODER_INDEX)
    hal.edges, hal.idx = 1, -4321
    b.tick(3000)                                        # the edge is seen: its frame goes with the next sample
    b.tick(4000)
    assert sent(hal, fwp.ENCODER_INDEX) == [bytes(fwp.Frames().encode_encoder_index(-4321, 1))]
    b.tick(5000)
    assert len(sent(hal, fwp.ENCODER_INDEX)) == 1       # once per edge, and every status period
    for k in range(6, 106):
        b.tick(k * 1000)
    assert len(sent(hal, fwp.ENCODER_INDEX)) == 2


def test_every_sample_sends_encoder_counts_then_pressures_and_status_every_100():
    hal, b = booted()
    n0 = len(hal.sent)
    hal.counts = -12345
    for k in range(250):
        b.tick(k * 1000)
    ids = [i for i, _d in hal.sent[n0:]]
    data = [i for i in ids if i in (fwp.ENCODER_COUNTS, fwp.PRESSURES)]
    assert data == [fwp.ENCODER_COUNTS, fwp.PRESSURES] * 250
    # the boot's pair, then one every 100 samples: never more than three frames in a sample (three TX
    # mailboxes), the board's own ahead of the sample's EncoderCounts and Pressures
    assert ids.count(fwp.BOARD_STATUS) == 3 and ids.count(fwp.HEARTBEAT_BOARD) == 3, ids.count(fwp.BOARD_STATUS)
    per_sample, n = [], 0
    for i in ids:
        n += 1
        if i == fwp.PRESSURES:
            per_sample.append(n)
            n = 0
    assert max(per_sample) == 3
    enc = sent(hal, fwp.ENCODER_COUNTS)
    assert enc[0][:4] == bytes.fromhex("c7cfffff") and enc[249][4:] == bytes((249, 0))


def test_adc_counts_to_loop_current_at_a_measured_supply():
    cfg = Config()
    Board(Hal(), cfg)
    for vdda in (3000, 3300, 3600):
        scale = logic.adc_scale(vdda, cfg)
        for ua in (3500, 4000, 7300, 12000, 19990, 20000, 21500):
            raw = (ua * cfg.shunt_mohm // 1000) * cfg.adc_full_scale // (vdda * 1000)   # uV -> counts
            lsb = vdda * 1000000 // (cfg.adc_full_scale * cfg.shunt_mohm) + 1               # uA per count
            got = logic.adc_to_ua(raw, scale)
            assert abs(got - ua) <= lsb, (vdda, ua, got)
    assert logic.ua_to_kpa(4000, cfg) == cfg.p_min_kpa and logic.ua_to_kpa(20000, cfg) == cfg.p_max_kpa


def test_the_supply_measured_each_status_period_scales_the_currents():
    hal, b = booted()
    hal.vdda = 3000
    hal.raw = [3723, 3723]               # 3.0 V of a 3.3-V scale, but the supply is 3.0 V: 2.727 V
    for k in range(1, 102):
        b.tick(k * 1000)
    p = sent(hal, fwp.PRESSURES)[-1]
    ua = p[0] | (p[1] << 8)
    assert abs(ua - 18182) <= 6, ua      # 2.727 V / 150 ohm


def test_unknown_board_settings_are_refused():
    try:
        Config(shunt=150)
    except AttributeError as e:
        assert "unknown board setting: shunt" in str(e)
    else:
        raise AssertionError("accepted")


def test_the_watchdog_is_fed_only_when_samples_ran():
    hal, b = booted()
    assert not b.feed_ok()
    b.tick(1000)
    assert b.feed_ok() and not b.feed_ok()


def test_the_sample_allocates_nothing():
    """Under MicroPython: a tick with the status read, the watchdogs and the frames, under heap_lock
    (any allocation raises MemoryError).  CPython has no heap lock: the case passes there vacuously
    and says so."""
    if not MICROPYTHON:
        return "skipped: CPython has no heap lock"
    import micropython
    hal = QuietHal()
    b = Board(hal, None, boot_id=1)
    b.boot(0)
    hb(b, fwp.PC_IDLE, 0)
    hb(b, fwp.PC_ACTIVE, 0)
    drive(b, 0)
    hal.edges, hal.idx = 1, 77
    t = 1000
    err = None
    micropython.heap_lock()
    try:
        while t <= 300000:                 # three status periods, an index edge, commands
            if t % 10000 == 0:
                b.on_frame(fwp.HEARTBEAT_PC, b"\x00\x02", 2, t)
            b.on_frame(fwp.MOTOR_COMMAND, b"\xfd\x64\x00\x01", 4, t)
            b.tick(t)
            t += 1000
    except MemoryError as e:
        err = e
    micropython.heap_unlock()
    assert err is None, "the sample allocated at t = %d us" % t
    assert b.running and hal.n_sent > 600


# ------------------------------------------------------------------------------------------ runner
def cases():
    g = globals()
    return [(k, g[k]) for k in sorted(g) if k.startswith("test_")]


def run(verbose=True):
    passed, failed = 0, 0
    for name, fn in cases():
        try:
            note = fn()
        except Exception as e:                      # noqa: BLE001
            failed += 1
            print("FAIL %s: %s %s" % (name, type(e).__name__, e))
            continue
        passed += 1
        if verbose:
            print("PASS %s%s" % (name, " (" + note + ")" if note else ""))
    print("%d passed, %d failed on %s" % (passed, failed, sys.implementation.name))
    return passed, failed
