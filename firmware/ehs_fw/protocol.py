# The bench's CAN frames (docs/can_protocol.md, config/can/ehs_bench.dbc) for the I/O board.
#
# MicroPython and CPython alike: only `struct`, ints and bytes.  Standard 11-bit ids, little-endian
# signals, unused bits sent as 1 (as the DBC's cantools encoder on the PC does).  The ids are the
# defaults of ehs_bridge.can.*; a board with other ids gets them from config.py.
# Tested byte for byte against cantools and the DBC in tests/firmware/test_firmware_logic.py.
import struct

MOTOR_COMMAND = 0x100
ENCODER_COUNTS = 0x180
PRESSURES = 0x181
BOARD_STATUS = 0x182
HEARTBEAT_PC = 0x070
HEARTBEAT_BOARD = 0x071

# MD03 command register values (= MotorCommand.Direction)
STOP, FORWARD, REVERSE = 0, 1, 2
SPEED_MAX = 243                      # the MD03 clamps 243..255 to 243
# HeartbeatPC.State / HeartbeatBoard.State
PC_INIT, PC_IDLE, PC_ACTIVE, PC_FAULT = 0, 1, 2, 3
BOARD_INIT, BOARD_OK, BOARD_FAULT = 0, 1, 3



class FrameError(ValueError):
    pass


def decode_motor_command(data):
    """MotorCommand (4 bytes) -> (direction, speed, acceleration, sequence)."""
    if len(data) != 4:
        raise FrameError("MotorCommand: DLC %d, expected 4" % len(data))
    d = data[0] & 0x03
    if d > REVERSE:
        raise FrameError("MotorCommand: direction 3 is not an MD03 command")
    speed = data[1]
    if speed > SPEED_MAX:
        raise FrameError("MotorCommand: speed %d above %d" % (speed, SPEED_MAX))
    return d, speed, data[2], data[3]


def encode_motor_command(direction, speed, acceleration, sequence):
    """The PC's frame (the tests' and the simulated PC's side)."""
    return bytes((0xFC | (direction & 0x03), speed & 0xFF, acceleration & 0xFF, sequence & 0xFF))


def decode_heartbeat_pc(data):
    """HeartbeatPC (2 bytes) -> (counter, state)."""
    if len(data) != 2:
        raise FrameError("HeartbeatPC: DLC %d, expected 2" % len(data))
    if data[1] > PC_FAULT:
        raise FrameError("HeartbeatPC: state %d unknown" % data[1])
    return data[0], data[1]


def encode_encoder_counts(counts, sample):
    """EncoderCounts (6 bytes): signed 32-bit x4 counts, sample mod 65536."""
    c = ((counts + 0x80000000) & 0xFFFFFFFF) - 0x80000000          # wrap like the 32-bit timer
    return struct.pack("<iH", c, sample & 0xFFFF)


def encode_pressures(i1_ua, i2_ua, p1_pa, p2_pa):
    """Pressures (8 bytes): loop currents in uA, the board's own pressures in kPa (clamped)."""
    def u16(v):
        v = int(v)
        return 0 if v < 0 else (0xFFFF if v > 0xFFFF else v)
    return struct.pack("<HHHH", u16(i1_ua), u16(i2_ua), u16(p1_pa // 1000), u16(p2_pa // 1000))


def encode_board_status(current_limit, over_temperature, busy, temperature, current_ds, counter, command_sequence):
    """BoardStatus (5 bytes): MD03 status bits (bits 3-7 unused: 1), temperature degC, current in
    0.1 A, counter, the last MotorCommand sequence applied."""
    flags = 0xF8 | (1 if current_limit else 0) | (2 if over_temperature else 0) | (4 if busy else 0)
    return bytes((flags, temperature & 0xFF, min(current_ds, 255) & 0xFF, counter & 0xFF, command_sequence & 0xFF))


def encode_heartbeat_board(counter, state):
    return bytes((counter & 0xFF, state & 0xFF))
