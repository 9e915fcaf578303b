"""A bounded DDS teardown: the process ends with its own exit code even if Fast DDS hangs.

Seen once on the CI VM (2026-12-13, a fresh-clone test run): a controller_node had sent its safe
command (acknowledged), left its loop and was destroying its node when Fast DDS 2.14 deadlocked.
gdb showed the main thread in ``rcl_node_fini -> rmw_destroy_node -> destroy_participant ->
DomainParticipant::set_listener`` spinning on ``steady_clock::now()``, a discovery thread
(``dds.udp``) in ``MyRTPSParticipantListener::onWriterDiscovery`` blocked on a mutex (a peer's
writers were being removed: the plant and the recorder exit at the same moment) and the event
thread in ``PDP::check_remote_participant_liveliness`` blocked too.  The process spun at 100 %
CPU for 20 minutes until killed; the experiment waiting for it timed out.  (Fast DDS has open
reports of the same family of teardown deadlocks.)

The loop's work is done by then, so the fix here is a watchdog armed just before teardown: a
POSIX timer whose expiry runs ``_exit(code)`` on a glibc helper thread (SIGEV_THREAD).  It needs
no GIL - the hung thread holds it inside the rclpy call - and it keeps the node's exit code.
faulthandler dumps the Python stacks a second earlier, so the log says what happened.  A normal
teardown takes milliseconds and exits long before the timer.
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import sys

CLOCK_MONOTONIC = 1
SIGEV_THREAD = 2
DEFAULT_SECONDS = float(os.environ.get("EHS_TEARDOWN_TIMEOUT", "15"))


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


class _SigevThread(ctypes.Structure):
    _fields_ = [("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p)]


class _SigevUn(ctypes.Union):
    _fields_ = [("pad", ctypes.c_int * 12), ("tid", ctypes.c_int), ("thread", _SigevThread)]


class _Sigevent(ctypes.Structure):
    # glibc's struct sigevent (64 bytes on LP64): union sigval, signo, notify, the union
    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int), ("notify", ctypes.c_int), ("un", _SigevUn)]


_armed = []     # keeps the timer (and its sigevent) referenced for the life of the process


def arm_exit_watchdog(code: int, seconds: float = DEFAULT_SECONDS, name: str = "") -> bool:
    """From now on the process ends with ``code`` after ``seconds`` at the latest.  Returns False
    (and changes nothing) where the timer is not available (not glibc, ``seconds`` <= 0)."""
    if seconds <= 0:
        return False
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        ev = _Sigevent()
        ev.notify = SIGEV_THREAD
        ev.value = int(code) & 0xFF                      # union sigval -> _exit's int argument
        ev.un.thread.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
        ev.un.thread.attribute = None
        timer = ctypes.c_void_p()
        if libc.timer_create(CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)) != 0:
            return False
        spec = _Itimerspec()
        spec.it_value.tv_sec = int(seconds)
        spec.it_value.tv_nsec = int((seconds - int(seconds)) * 1e9)
        if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
            return False
    except (OSError, AttributeError):
        return False
    _armed.append((ev, timer, spec))
    sys.stdout.flush()
    sys.stderr.flush()
    # the stacks one second before, so that a fired watchdog is visible in the log
    faulthandler.dump_traceback_later(max(seconds - 1.0, 0.1), exit=False)
    return True
