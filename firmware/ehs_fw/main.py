# The I/O board's firmware entry point (pyboard v1.1, MicroPython): copied to the board as main.py
# with logic.py, protocol.py, hal_pyb.py (and an optional config.py) - firmware/README.md.
#
# A hardware timer at 1 kHz schedules each sample (micropython.schedule: the sample itself runs
# outside the interrupt, where I2C and CAN may allocate); the main loop takes the PC's frames.
import micropython
import pyb
import time

from hal_pyb import PybHal
from logic import Board, Config

try:
    import config                    # the bench's own settings (optional)
    cfg = Config(**config.SETTINGS)
except ImportError:
    cfg = Config()

hal = PybHal()
board = Board(hal, cfg)
late = [0]
_clock = [time.ticks_us(), 0]        # last ticks_us reading, microseconds since start (never wraps)


def now_us():
    # time.ticks_us wraps (2^30 us on the pyboard, ~18 min): the board's logic gets a running count
    n = time.ticks_us()
    _clock[1] += time.ticks_diff(n, _clock[0])
    _clock[0] = n
    return _clock[1]


def _sample(_arg):
    board.tick(now_us())


def _irq(_timer):
    try:
        micropython.schedule(_sample, None)
    except RuntimeError:
        late[0] += 1                 # the previous sample still queued: counted, not stacked


timer = pyb.Timer(4, freq=1000000 // cfg.sample_us, callback=_irq)
while True:
    for can_id, data in hal.can_poll():
        board.on_frame(can_id, data, now_us())
    pyb.wfi()                         # sleep until the next interrupt (timer or CAN)
