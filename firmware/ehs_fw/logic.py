# The I/O board's logic, hardware-free: what the firmware does at every sample and on every frame.
#
# Runs unchanged under MicroPython (main.py, with hal_pyb.PybHal) and under CPython (the tests and
# the software bench, with a simulated hardware layer).  The hardware layer `hal` provides:
#   hal.encoder_count() -> int          the x4 quadrature counter, latched now (32-bit timer)
#   hal.adc_read() -> (raw1, raw2)      the two transmitters' shunt voltages, ADC counts
#   hal.md03_write(register, values)    I2C write of consecutive MD03 registers from `register`
#   hal.md03_read(register, n) -> bytes I2C read of n MD03 registers
#   hal.can_send(can_id, data)          queue one standard data frame
# Times are integer microseconds from the caller's clock (time.ticks_us on the board, the
# simulation's clock in the tests); nothing here reads a clock, so every path is testable.
#
# Safety (docs/can_protocol.md, "What the board must do"): the motor is stopped by the board itself
#  - when no HeartbeatPC came for heartbeat_timeout_us (200 ms), or one says State 3 (PC fault);
#  - when MotorCommands stop for command_timeout_us while the motor turns (the PC's process died
#    between two heartbeats, or its bus stalled);
#  - on the MD03's over-current or over-temperature flag (status register bits 1 and 2): the board
#    enters its fault state (HeartbeatBoard State 3), latched until the PC sends State 1 (idle:
#    its output disabled, the way the bridge's ~/reset passes through inactive) with the flags clear.
# A stop writes the MD03's command register 0 (instant stop) and speed 0.
from protocol import (BOARD_FAULT, BOARD_INIT, BOARD_OK, BOARD_STATUS, ENCODER_COUNTS, HEARTBEAT_BOARD,
                      HEARTBEAT_PC, MOTOR_COMMAND, PC_FAULT, PC_IDLE, PRESSURES, STOP, FrameError,
                      decode_heartbeat_pc, decode_motor_command, encode_board_status, encode_encoder_counts,
                      encode_heartbeat_board, encode_pressures)

# MD03 registers (Devantech MD03 / MD04 data sheet, I2C mode)
REG_COMMAND, REG_STATUS, REG_SPEED, REG_ACCELERATION, REG_TEMPERATURE, REG_CURRENT = 0, 1, 2, 3, 4, 5
ST_ACCELERATING, ST_OVER_CURRENT, ST_OVER_TEMPERATURE, ST_BUSY = 0x01, 0x02, 0x04, 0x80


class Config:
    """The board's constants (config.py on the board overrides them)."""
    sample_us = 1000                  # 1 kHz sampling from a hardware timer
    heartbeat_timeout_us = 200000     # no HeartbeatPC for this long: stop
    command_timeout_us = 50000        # no MotorCommand for this long while the motor turns: stop
    status_every = 100                # samples between BoardStatus + HeartbeatBoard (100 ms)
    adc_full_scale = 4095             # 12-bit ADC
    adc_vref_uv = 3300000             # ADC reference [uV]
    shunt_mohm = 150000               # 4-20 mA loop shunt [milliohm]: 150 ohm -> 3.0 V at 20 mA
    p_min_pa = 0                      # the board's own (informational) scaling: pressure at 4 mA
    p_max_pa = 25000000               # ... and at 20 mA (SEN-8700, 25 MPa)
    md03_current_ds_per_count = 1     # MD03 current register -> 0.1 A (approximate, as the data sheet)

    def __init__(self, **kw):
        for k, v in kw.items():
            if not hasattr(Config, k):
                raise AttributeError("unknown board setting: " + k)
            setattr(self, k, v)


def adc_to_ua(raw, cfg):
    """Shunt voltage in ADC counts -> loop current [uA] (integer arithmetic: no float on the path)."""
    uv = raw * cfg.adc_vref_uv // cfg.adc_full_scale
    return uv * 1000 // cfg.shunt_mohm


def ua_to_pa(ua, cfg):
    """Loop current [uA] -> pressure [Pa] over 4-20 mA (the board's informational scaling)."""
    return cfg.p_min_pa + (ua - 4000) * (cfg.p_max_pa - cfg.p_min_pa) // 16000


class Board:
    def __init__(self, hal, cfg=None):
        self.hal = hal
        self.cfg = cfg or Config()
        self.state = BOARD_INIT
        self.sample = 0               # EncoderCounts.Sample (+1 per sample, mod 65536 on the wire)
        self.t_heartbeat = None       # last HeartbeatPC [us]
        self.t_command = None         # last applied MotorCommand [us]
        self.pc_state = None
        self.running = False          # a non-stop command is applied to the MD03
        self.applied = (STOP, 0, 0)   # (direction, speed, acceleration) in the MD03
        self.sequence = 0             # the last MotorCommand.Sequence applied
        self.status = (0, 0, 0)       # MD03 (status, temperature, current) of the last read
        self.status_counter = 0
        self.heartbeat_counter = 0
        self.stop_reason = ""
        self.stops = 0
        self.bad_frames = 0
        self.commands = 0             # MotorCommands decoded
        self.received = -1            # the Sequence of the last one decoded (applied or refused)
        self.fault = ""

    # ------------------------------------------------------------------ frames from the PC
    def on_frame(self, can_id, data, now_us):
        try:
            if can_id == MOTOR_COMMAND:
                self._motor_command(decode_motor_command(data), now_us)
            elif can_id == HEARTBEAT_PC:
                self._heartbeat(decode_heartbeat_pc(data), now_us)
        except FrameError:
            self.bad_frames += 1      # counted and dropped; a bad command changes nothing

    def _heartbeat(self, hb, now_us):
        _counter, state = hb
        self.t_heartbeat = now_us
        self.pc_state = state
        if self.state == BOARD_INIT:
            self.state = BOARD_OK
        if state == PC_FAULT:
            self.stop("PC heartbeat reports its fault state")
        elif state == PC_IDLE and self.state == BOARD_FAULT:
            st = self.status[0]
            if not st & (ST_OVER_CURRENT | ST_OVER_TEMPERATURE):
                self.state, self.fault = BOARD_OK, ""        # re-armed through the PC's idle state

    def _motor_command(self, cmd, now_us):
        direction, speed, accel, seq = cmd
        self.commands += 1
        self.received = seq
        if direction == STOP or speed == 0:
            self.stop("")                                    # a stop is always applied
            self.sequence = seq
            self.t_command = now_us
            return
        if self.state != BOARD_OK or self.pc_state == PC_FAULT or not self._heartbeat_alive(now_us):
            return                                           # not allowed to drive: stays stopped
        want = (direction, speed, accel)
        if want != self.applied:
            # speed and acceleration first, then the direction command, which the MD03 needs re-issued
            # after a speed change (its data sheet); nothing when nothing changed: each I2C write costs
            # bus time (firmware/README.md, "The 1 ms budget")
            if (speed, accel) != self.applied[1:]:
                self.hal.md03_write(REG_SPEED, bytes((speed, accel)))
            self.hal.md03_write(REG_COMMAND, bytes((direction,)))
            self.applied = want
        self.running = True
        self.sequence = seq
        self.t_command = now_us

    def _heartbeat_alive(self, now_us):
        return self.t_heartbeat is not None and now_us - self.t_heartbeat <= self.cfg.heartbeat_timeout_us

    # ------------------------------------------------------------------ the motor
    def stop(self, reason):
        """Instant stop: command register 0, speed 0 (written even if already stopped when there is a
        reason: the MD03 holds no watchdog of its own)."""
        if self.running or reason:
            self.hal.md03_write(REG_SPEED, bytes((0, self.applied[2])))
            self.hal.md03_write(REG_COMMAND, bytes((STOP,)))
            if self.running:
                self.stops += 1
            self.running = False
            self.applied = (STOP, 0, self.applied[2])
            if reason:
                self.stop_reason = reason

    # ------------------------------------------------------------------ the 1 kHz sample
    def tick(self, now_us):
        """One sample: latch and send the encoder counts and both loop currents (EncoderCounts then
        Pressures), run the watchdogs, and every status_every samples read the MD03 and send
        BoardStatus and HeartbeatBoard."""
        cfg = self.cfg
        hal = self.hal
        counts = hal.encoder_count()
        r1, r2 = hal.adc_read()
        hal.can_send(ENCODER_COUNTS, encode_encoder_counts(counts, self.sample))
        i1, i2 = adc_to_ua(r1, cfg), adc_to_ua(r2, cfg)
        hal.can_send(PRESSURES, encode_pressures(i1, i2, ua_to_pa(i1, cfg), ua_to_pa(i2, cfg)))
        self.sample += 1
        # watchdogs
        if self.running:
            if not self._heartbeat_alive(now_us):
                self.stop("no PC heartbeat for %d ms" % ((now_us - (self.t_heartbeat or now_us)) // 1000))
            elif self.t_command is not None and now_us - self.t_command > cfg.command_timeout_us:
                self.stop("no MotorCommand for %d ms" % ((now_us - self.t_command) // 1000))
        if self.sample % cfg.status_every == 0:
            self._status()

    def _status(self):
        regs = self.hal.md03_read(REG_STATUS, 5)            # status, speed, acceleration, temperature, current
        st, temp, cur = regs[0], regs[3], regs[4]
        self.status = (st, temp, cur)
        if st & (ST_OVER_CURRENT | ST_OVER_TEMPERATURE) and self.state != BOARD_FAULT:
            self.fault = "MD03 " + ("over-current" if st & ST_OVER_CURRENT else "over-temperature")
            self.state = BOARD_FAULT
            self.stop(self.fault)
        self.status_counter = (self.status_counter + 1) & 0xFF
        self.heartbeat_counter = (self.heartbeat_counter + 1) & 0xFF
        self.hal.can_send(BOARD_STATUS, encode_board_status(
            st & ST_OVER_CURRENT, st & ST_OVER_TEMPERATURE, st & ST_BUSY, temp,
            cur * self.cfg.md03_current_ds_per_count, self.status_counter, self.sequence))
        self.hal.can_send(HEARTBEAT_BOARD, encode_heartbeat_board(self.heartbeat_counter, self.state))
