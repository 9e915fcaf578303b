"""The bounded DDS teardown (ehs_ros.teardown): a process whose teardown hangs with the GIL held
(as Fast DDS 2.14 did once here, inside rcl_node_fini) still ends, with its own exit code."""
import subprocess
import sys

PROBE = r'''
import ctypes, sys
from ehs_ros.teardown import arm_exit_watchdog
print("armed", arm_exit_watchdog(int(sys.argv[1]), float(sys.argv[2])), flush=True)
if sys.argv[3] == "hang":
    ctypes.PyDLL("libc.so.6").sleep(60)     # a C call that keeps the GIL, like the hung teardown
sys.exit(3)
'''


def _probe(*args):
    return subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, timeout=120)


def test_a_hung_teardown_ends_with_the_nodes_exit_code_and_a_stack_dump():
    """The watchdog's own marks, no wall clock: the exit code it was given (the 60-s hang, had it ended
    by itself, would exit 3) and its stack dump."""
    r = _probe("5", "1.5", "hang")
    assert "armed True" in r.stdout
    assert r.returncode == 5, (r.returncode, r.stderr[-2000:])
    assert "Timeout (" in r.stderr and "most recent call first" in r.stderr


def test_a_normal_exit_is_not_delayed_and_keeps_its_code():
    """Exited by itself: its own code and no dump (a delay to the 20-s timer would give 7 and a dump)."""
    r = _probe("7", "20", "exit")
    assert r.returncode == 3 and "Timeout (" not in r.stderr, (r.returncode, r.stderr[-2000:])
