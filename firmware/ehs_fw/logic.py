# The I/O board's logic, hardware-free: what the firmware does at boot, at every sample, on every frame.
#
# Runs unchanged under MicroPython (main.py with hal_pyb.PybHal) and under CPython (the tests and every
# emulated board of the project: ehs_hw_bridge.board_model puts models of the MD03, the encoder and the
# transmitters behind the same hardware layer).  The hardware layer `hal` provides:
#   hal.encoder_count() -> int            the x4 quadrature counter, latched now (TIM2, unwrapped)
#   hal.index_edges() -> int              index (Z) edges seen since boot (the timer's input capture)
#   hal.index_count() -> int              the counter latched at the last index edge
#   hal.adc1(), hal.adc2() -> int         the two transmitters' shunt voltages, ADC counts
#   hal.vdda_mv() -> int                  the ADC's supply measured against VREFINT [mV], 0 if unknown
#   hal.md03_write(register, buf)         I2C write of consecutive MD03 registers (raises OSError)
#   hal.md03_read_into(register, buf)     I2C read of len(buf) MD03 registers (raises OSError)
#   hal.can_send(can_id, buf)             queue one standard data frame (the buffer is copied)
#   hal.motor_power(on)                   the fail-safe "motor power" output (energised = may drive)
#   hal.estop_open() -> bool              the hardwired e-stop chain reads open
# Times are microseconds on the caller's clock modulo 2^30 (time.ticks_us() on the stm32 port; any
# running count in the tests, masked here); nothing here reads a clock, so every path is testable.
#
# Safety (firmware/README.md, "What the board does on its own"):
#  - boot(): before anything else, MD03 command 0 and speed 0; the motor power output stays open;
#  - the motor power output is energised only while the PC is active (HeartbeatPC State 2), its
#    heartbeat is alive, the e-stop chain is closed and no fault is latched; it opens on every
#    board-side fault, so that a relay or contactor in the MD03's motor supply stops the pump without I2C;
#  - no HeartbeatPC for heartbeat_timeout_us while the power is on, no MotorCommand for
#    command_timeout_us while the motor turns, an I2C error, the MD03's current or thermal limit held
#    (current_limit_trip_us, over_temperature_trip_us: a normal start raises them briefly), the
#    hardwired e-stop, an exception in the main loop: stop, power open, fault latched (HeartbeatBoard
#    State 3, BoardStatus.Fault says which);
#  - after a boot the board takes no drive command and keeps the power open until the PC has said
#    State 1 (idle) since that boot: a PC that was driving before a reset still says active, and its
#    commands in flight were meant for the board before the reset (the PC answers the board's new boot
#    id, HeartbeatBoard State 0, with State 1 once it has judged the boot);
#  - a latched fault re-arms only when the PC says State 1 (idle: its output disabled) and the cause
#    is gone (for an I2C fault: the stop written again succeeds); drive commands need State 2;
#  - a PC stop frame always reaches the MD03 (command 0 first: the instant stop), and while stopped
#    the stop is written again every status period (the MD03 holds its last command, it has no
#    watchdog of its own);
#  - the MD03 is talked to at every sample (a command write, or else a 1-byte read of its status
#    register), so an I2C failure shows within one sample whatever the commands do; every I2C error is
#    caught, counted and reported; the main loop's watchdog (machine.WDT, fed only when samples run)
#    resets a hung board, whose boot path stops the motor.
from .protocol import (BAD, BOARD_FAULT, BOARD_INIT, BOARD_OK, BOARD_STATUS,
                       ENCODER_COUNTS, ENCODER_INDEX, FAULT_COMMAND_TIMEOUT, FAULT_CURRENT_LIMIT,
                       FAULT_ESTOP, FAULT_I2C, FAULT_INTERNAL, FAULT_NONE, FAULT_OVER_TEMPERATURE,
                       FAULT_PC_HEARTBEAT, FLAG_BUSY, FLAG_CURRENT_LIMIT, FLAG_ESTOP_OPEN, FLAG_MOTOR_POWER,
                       FLAG_OVER_TEMPERATURE, Frames, HEARTBEAT_BOARD, HEARTBEAT_PC, MOTOR_COMMAND,
                       PC_ACTIVE, PC_FAULT, PC_IDLE, PRESSURES, STOP, decode_heartbeat_pc,
                       decode_motor_command)

# MD03 registers (Devantech MD03 data sheet, I2C mode)
REG_COMMAND, REG_STATUS, REG_SPEED, REG_ACCELERATION, REG_TEMPERATURE, REG_CURRENT = 0, 1, 2, 3, 4, 5
# MD03 status register: limiter indicators, not faults (the MD03 limits its current at 20 A and
# reduces it when hot; a normal start can raise both for a moment)
ST_ACCELERATING, ST_CURRENT_LIMIT, ST_OVER_TEMPERATURE, ST_BUSY = 0x01, 0x02, 0x04, 0x80

TICKS_MASK = 0x3FFFFFFF              # time.ticks_us() of the stm32 port counts modulo 2^30
# The board's own frames wait in an outbox and go out one a sample, before that sample's EncoderCounts and
# Pressures: the bxCAN controller has three TX mailboxes and a frame holds one for ~110-130 us at 1 Mbit/s,
# so four frames sent within one sample (the two of the sample, HeartbeatBoard, BoardStatus) would lose
# the fourth (CAN.send with timeout 0 raises; tests/firmware/test_stm32_double.py).
OUT_HEARTBEAT, OUT_STATUS, OUT_INDEX = 1, 2, 4


def elapsed(now, then):
    """Microseconds from ``then`` to ``now`` on the 2^30 tick clock (a small int: no allocation)."""
    return (now - then) & TICKS_MASK


class Config:
    """The board's constants (config.py on the board overrides them: SETTINGS = {...})."""
    sample_us = 1000                  # 1 kHz sampling from a hardware timer
    heartbeat_timeout_us = 200000     # no HeartbeatPC for this long while the power is on: stop
    command_timeout_us = 50000        # no MotorCommand for this long while the motor turns: stop
    status_every = 100                # samples between BoardStatus + HeartbeatBoard (100 ms)
    current_limit_trip_us = 1000000   # the MD03's current limit held this long: a stall, stop
    over_temperature_trip_us = 300000  # its thermal limit held this long: stop
    adc_full_scale = 4095             # 12-bit ADC
    adc_vref_mv = 3300                # the ADC's supply when the board cannot measure it (hal.vdda_mv() 0)
    shunt_mohm = 150000               # 4-20 mA loop shunt [milliohm]: 150 ohm -> 3.0 V at 20 mA
    p_min_kpa = 0                     # the board's own (informational) scaling: pressure at 4 mA
    p_max_kpa = 25000                 # ... and at 20 mA (SEN-8700, 25 MPa)
    md03_current_ds_per_count = 1     # MD03 current register -> 0.1 A (approximate, as the data sheet)
    wdt_timeout_ms = 50               # machine.WDT: a hung main loop resets the board (main.py)

    def __init__(self, **kw):
        for k in kw:
            if not hasattr(Config, k):
                raise AttributeError("unknown board setting: " + k)
            setattr(self, k, kw[k])


def adc_scale(vdda_mv, cfg):
    """The fixed-point factor of adc_to_ua at a measured supply: uA = (raw * factor) >> 15.  The factor
    is computed in two steps so that no intermediate leaves MicroPython's small ints (31 bits)."""
    return (vdda_mv * cfg._adc_c) >> 12


def adc_to_ua(raw, scale):
    """Shunt voltage in ADC counts -> loop current [uA] (integer arithmetic: no float, no allocation)."""
    return (raw * scale) >> 15


def ua_to_kpa(ua, cfg):
    """Loop current [uA] -> pressure [kPa] over 4-20 mA (the board's informational scaling)."""
    return cfg.p_min_kpa + (ua - 4000) * (cfg.p_max_kpa - cfg.p_min_kpa) // 16000


class Board:
    def __init__(self, hal, cfg=None, boot_id=0, reset_cause=0):
        self.hal = hal
        self.cfg = cfg = cfg or Config()
        # uA per ADC count at 1 mV of supply, << 27 (computed once, big ints allowed here)
        cfg._adc_c = (1000000 << 27) // (cfg.adc_full_scale * cfg.shunt_mohm)
        self.scale = adc_scale(cfg.adc_vref_mv, cfg)
        self.frames = Frames()
        self.boot_id = boot_id & 0xFFFF
        self.reset_cause = reset_cause
        self.state = BOARD_INIT
        self.fault = FAULT_NONE       # the latched fault (BoardStatus.Fault), FAULT_NONE when none
        self.sample = 0               # EncoderCounts.Sample (+1 per sample, mod 65536)
        self._until_status = cfg.status_every
        self.t_heartbeat = 0          # last HeartbeatPC [us, 2^30 clock]
        self.hb_alive = False         # a HeartbeatPC within heartbeat_timeout_us (cleared by tick)
        self.t_command = 0            # last MotorCommand [us]
        self.pc_state = -1            # the last HeartbeatPC State (-1: none yet)
        self.running = False          # a non-stop command is applied to the MD03
        self.power = False            # the motor power output is energised
        self.direction = STOP         # what the MD03 registers hold (as last written)
        self.speed = 0
        self.accel = 0
        self.sequence = 0             # the last MotorCommand.Sequence applied
        self.received = -1            # the Sequence of the last MotorCommand decoded (applied or refused)
        self.commands = 0             # MotorCommands decoded
        self.bad_frames = 0
        self.i2c_errors = 0
        self.stops = 0                # stops of a running motor
        self.late = 0                 # samples that were due while the previous one still ran (main.py)
        self.md03_status = 0          # MD03 (status, temperature, current) of the last read
        self.md03_temperature = 0
        self.md03_current = 0
        self.limit_since = -1         # the MD03 limiter flag seen first at (-1: not raised)
        self.temp_since = -1
        self.counter = 0              # BoardStatus / HeartbeatBoard counter
        self.index_sent = 0           # index edges already reported
        self.outbox = 0               # board frames due (OUT_*), sent one a sample ahead of the sample's two
        self.fed = 0                  # samples since the main loop last fed the watchdog
        self._w1 = bytearray(1)       # I2C buffers, allocated once
        self._w2 = bytearray(2)
        self._r1 = bytearray(1)
        self._r5 = bytearray(5)
        self._talked = False          # an I2C transaction with the MD03 went through in this sample

    # ------------------------------------------------------------------ boot
    def boot(self, now_us):
        """The first thing after power-up or any reset: the MD03 holds whatever it was last told (it
        has no watchdog), so write the stop; the motor power output stays open; announce the boot
        (HeartbeatBoard with the new boot id, then BoardStatus)."""
        now_us &= TICKS_MASK
        self.hal.motor_power(False)
        self.power = False
        if not self._write_stop():
            self.state, self.fault = BOARD_FAULT, FAULT_I2C      # the MD03 is not known to be stopped
        self.t_command = now_us
        self._status_frames()

    # ------------------------------------------------------------------ frames from the PC
    def on_frame(self, can_id, data, n, now_us):
        """One received frame, ``data[:n]`` (a buffer the caller reuses)."""
        now_us &= TICKS_MASK
        if can_id == MOTOR_COMMAND:
            cmd = decode_motor_command(data, n)
            if cmd == BAD:
                self.bad_frames += 1      # counted and dropped; a bad command changes nothing
            else:
                self._motor_command(cmd >> 24, (cmd >> 16) & 0xFF, (cmd >> 8) & 0xFF, cmd & 0xFF, now_us)
        elif can_id == HEARTBEAT_PC:
            st = decode_heartbeat_pc(data, n)
            if st == BAD:
                self.bad_frames += 1
            else:
                self._heartbeat(st, now_us)

    def _heartbeat(self, st, now_us):
        self.t_heartbeat = now_us
        self.hb_alive = True
        self.pc_state = st
        if self.state == BOARD_INIT and st == PC_IDLE:
            # a new boot is taken up only through the PC's idle: a PC that drove the board before its reset
            # still says active, and its commands in flight were meant for the board before the reset - they
            # are refused (power open) until the PC has heard the new boot id and said idle (State 1)
            self.state = BOARD_OK
            self._status_frames()                            # the PC learns at once that the board hears it
        if st == PC_FAULT:
            self.stop()                                      # the PC's own fault: stopped, power open
        elif st == PC_IDLE and self.state == BOARD_FAULT:
            self._rearm()
        self._update_power()

    def _rearm(self):
        """A latched fault is cleared through the PC's idle state when its cause is gone."""
        f = self.fault
        if f == FAULT_ESTOP and self.hal.estop_open():
            return
        if f == FAULT_CURRENT_LIMIT and self.md03_status & ST_CURRENT_LIMIT:
            return
        if f == FAULT_OVER_TEMPERATURE and self.md03_status & ST_OVER_TEMPERATURE:
            return
        if not self._write_stop():                           # the MD03 must answer (an I2C fault's cause)
            return
        self.state, self.fault = BOARD_OK, FAULT_NONE
        self.limit_since = self.temp_since = -1
        self._status_frames()

    def _motor_command(self, direction, speed, accel, seq, now_us):
        self.commands += 1
        self.received = seq
        if direction == STOP or speed == 0:
            self.stop()                                      # a stop always reaches the MD03
            self.sequence = seq
            self.t_command = now_us
            return
        if self.state != BOARD_OK or self.pc_state != PC_ACTIVE or not self.hb_alive or not self.power:
            return                                           # not allowed to drive: stays stopped
        if direction != self.direction or speed != self.speed or accel != self.accel:
            # speed and acceleration first, then the direction command, which the MD03 needs re-issued
            # after a speed change (its data sheet); nothing when nothing changed: each I2C write costs
            # bus time (firmware/README.md, "The 1 ms budget")
            try:
                if speed != self.speed or accel != self.accel:
                    w = self._w2
                    w[0], w[1] = speed, accel
                    self.hal.md03_write(REG_SPEED, w)
                    self.speed, self.accel = speed, accel
                w = self._w1
                w[0] = direction
                self.hal.md03_write(REG_COMMAND, w)
                self.direction = direction
                self._talked = True
            except OSError:
                self._i2c_fault()
                return
        self.running = True
        self.sequence = seq
        self.t_command = now_us

    # ------------------------------------------------------------------ the motor
    def _write_stop(self):
        """MD03 command 0 (the instant stop) first, then speed 0; True if both writes went through."""
        hal = self.hal
        try:
            w = self._w1
            w[0] = STOP
            hal.md03_write(REG_COMMAND, w)
            self.direction = STOP
            w = self._w2
            w[0], w[1] = 0, self.accel
            hal.md03_write(REG_SPEED, w)
            self.speed = 0
            self._talked = True
            return True
        except OSError:
            self.i2c_errors += 1
            return False

    def stop(self):
        """Stop the motor: the stop written to the MD03, always (see _write_stop)."""
        if self.running:
            self.stops += 1
        self.running = False
        if not self._write_stop() and self.fault != FAULT_I2C:
            self._latch(FAULT_I2C)

    def _latch(self, fault):
        """Enter the fault state (the first cause kept): power open, motor stopped."""
        self.power = False
        self.hal.motor_power(False)
        if self.state != BOARD_FAULT:
            self.state, self.fault = BOARD_FAULT, fault
            self.stop()
            self._status_frames()

    def _i2c_fault(self):
        self.i2c_errors += 1
        self._latch(FAULT_I2C)

    def fail(self, fault=FAULT_INTERNAL):
        """A fault the caller found (main.py: an exception in its loop)."""
        self._latch(fault)

    def _update_power(self):
        on = (self.state == BOARD_OK and self.pc_state == PC_ACTIVE and self.hb_alive
              and not self.hal.estop_open())
        if on != self.power:
            self.power = on
            self.hal.motor_power(on)
            if not on:
                self.stop()

    # ------------------------------------------------------------------ the 1 kHz sample
    def tick(self, now_us):
        """One sample: latch and send the encoder counts and both loop currents (EncoderCounts then
        Pressures), run the watchdogs, report a new index edge, and every status_every samples read
        the MD03 and send BoardStatus and HeartbeatBoard.  Allocates nothing."""
        now_us &= TICKS_MASK
        cfg = self.cfg
        hal = self.hal
        fr = self.frames
        counts = hal.encoder_count()
        r1 = hal.adc1()
        r2 = hal.adc2()
        if self.outbox:
            self._send_one()
        hal.can_send(ENCODER_COUNTS, fr.encode_encoder_counts(counts, self.sample))
        scale = self.scale
        i1 = adc_to_ua(r1, scale)
        i2 = adc_to_ua(r2, scale)
        hal.can_send(PRESSURES, fr.encode_pressures(i1, i2, ua_to_kpa(i1, cfg), ua_to_kpa(i2, cfg)))
        self.sample = (self.sample + 1) & 0xFFFF
        self.fed += 1
        edges = hal.index_edges()
        if edges != self.index_sent:
            self.index_sent = edges
            self.outbox |= OUT_INDEX
        self._until_status -= 1
        status = self._until_status <= 0
        if not self._talked and not status:                  # nothing written this sample: ask the MD03
            try:                                             # (a status sample reads it in full below)
                hal.md03_read_into(REG_STATUS, self._r1)
                self.md03_status = self._r1[0]
            except OSError:
                self._i2c_fault()
        self._talked = False
        # watchdogs
        if self.hb_alive and elapsed(now_us, self.t_heartbeat) > cfg.heartbeat_timeout_us:
            self.hb_alive = False
            if self.power or self.running:
                self._latch(FAULT_PC_HEARTBEAT)
        if self.running and elapsed(now_us, self.t_command) > cfg.command_timeout_us:
            self._latch(FAULT_COMMAND_TIMEOUT)
        if (self.power or self.running) and hal.estop_open():
            self._latch(FAULT_ESTOP)
        if status:
            self._until_status = cfg.status_every
            self._status(now_us)

    def repeat_sample(self):
        """The next tick sends the last sample's number again (a lockstep emulation resends a sample
        its PC has not answered; the board itself never does)."""
        self.sample = (self.sample - 1) & 0xFFFF
        self._until_status += 1

    def _send_one(self):
        """The most urgent frame of the outbox: BoardStatus first (it names a fault: the PC learns the cause
        with the first frame that tells it), then HeartbeatBoard (the state), then the index - except while
        the board waits for the PC's idle after its boot (State 0): then HeartbeatBoard, whose boot id the PC
        judges before it answers, goes first."""
        fr = self.frames
        hal = self.hal
        if self.outbox & OUT_STATUS and not (self.state == BOARD_INIT and self.outbox & OUT_HEARTBEAT):
            self.outbox &= ~OUT_STATUS
            st = self.md03_status
            flags = ((FLAG_CURRENT_LIMIT if st & ST_CURRENT_LIMIT else 0)
                     | (FLAG_OVER_TEMPERATURE if st & ST_OVER_TEMPERATURE else 0)
                     | (FLAG_BUSY if st & ST_BUSY else 0)
                     | (FLAG_MOTOR_POWER if self.power else 0)
                     | (FLAG_ESTOP_OPEN if hal.estop_open() else 0))
            hal.can_send(BOARD_STATUS, fr.encode_board_status(
                flags, self.md03_temperature, self.md03_current * self.cfg.md03_current_ds_per_count, self.counter,
                self.sequence, self.fault, self.i2c_errors, self.late))
        elif self.outbox & OUT_HEARTBEAT:
            self.outbox &= ~OUT_HEARTBEAT
            hal.can_send(HEARTBEAT_BOARD, fr.encode_heartbeat_board(self.counter, self.state, self.boot_id,
                                                                    self.reset_cause))
        elif self.outbox & OUT_INDEX:
            self.outbox &= ~OUT_INDEX
            hal.can_send(ENCODER_INDEX, fr.encode_encoder_index(hal.index_count(), self.index_sent))

    def _status(self, now_us):
        """Every status period: read the MD03 (status, speed, acceleration, temperature, current), judge
        its limiter flags by how long they hold, re-assert a stop, measure the ADC's supply, report."""
        r = self._r5
        try:
            self.hal.md03_read_into(REG_STATUS, r)
        except OSError:
            self._i2c_fault()
        else:
            st = r[0]
            self.md03_status, self.md03_temperature, self.md03_current = st, r[3], r[4]
            self.limit_since = self._held(st & ST_CURRENT_LIMIT, self.limit_since, now_us,
                                          self.cfg.current_limit_trip_us, FAULT_CURRENT_LIMIT)
            self.temp_since = self._held(st & ST_OVER_TEMPERATURE, self.temp_since, now_us,
                                         self.cfg.over_temperature_trip_us, FAULT_OVER_TEMPERATURE)
        if not self.running and not self._write_stop() and self.state != BOARD_FAULT:
            self._latch(FAULT_I2C)                           # the stop, said again (the MD03 holds commands)
        mv = self.hal.vdda_mv()
        self.scale = adc_scale(mv if mv > 0 else self.cfg.adc_vref_mv, self.cfg)
        self._status_frames()
        if self.index_sent:
            self.outbox |= OUT_INDEX                         # repeated: a PC that starts late learns it

    def _held(self, flag, since, now_us, limit_us, fault):
        """A limiter flag's onset time (-1 when clear); latches ``fault`` once it has held limit_us."""
        if not flag:
            return -1
        if since < 0:
            return now_us
        if elapsed(now_us, since) >= limit_us and self.state != BOARD_FAULT:
            self._latch(fault)
        return since

    def _status_frames(self):
        """HeartbeatBoard and BoardStatus are due (every status period, and at once on a change of state:
        boot, the PC heard, a fault latched, a re-arm); the outbox sends them over the next samples."""
        self.counter = (self.counter + 1) & 0xFF
        self.outbox |= OUT_HEARTBEAT | OUT_STATUS

    # ------------------------------------------------------------------ the main loop's watchdog
    def feed_ok(self):
        """True (and counted) when samples ran since the last call: the main loop then feeds
        machine.WDT, so that a hung loop and a sampling that stopped both end in a reset."""
        if self.fed:
            self.fed = 0
            return True
        return False
