"""The ``loopcan`` python-can interface (ehs_hw_bridge.loopcan): frames between processes over UDP on
127.0.0.1, as a CAN bus carries them."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import can
import pytest

from conftest import wait_for


@pytest.fixture
def root(tmp_path, monkeypatch):
    d = tmp_path / "ucan"
    monkeypatch.setenv("EHS_LOOPCAN_DIR", str(d))
    return d


def _frames():
    yield can.Message(arbitration_id=0x100, data=b"", is_extended_id=False)
    for n in range(9):
        yield can.Message(arbitration_id=0x180 + n, data=bytes(range(n)), is_extended_id=False)
    yield can.Message(arbitration_id=0x1ABCDEF0, data=b"\xff" * 8, is_extended_id=True)
    yield can.Message(arbitration_id=0x7FF, is_remote_frame=True, dlc=4, is_extended_id=False)
    yield can.Message(arbitration_id=0x123, data=bytes(range(64)), is_fd=True, bitrate_switch=True,
                      is_extended_id=False)


def _same(a: can.Message, b: can.Message) -> bool:
    return a.equals(b, timestamp_delta=None, check_channel=False, check_direction=False)


def test_a_frame_reaches_every_other_node_of_the_channel_and_not_its_sender(root):
    a = can.Bus(interface="loopcan", channel="bench")         # through python-can's entry point
    b = can.Bus(interface="loopcan", channel="bench")
    c = can.Bus(interface="loopcan", channel="bench")
    other = can.Bus(interface="loopcan", channel="elsewhere")
    try:
        assert type(a).__name__ == "LoopCanBus"
        for f in _frames():
            a.send(f)
            for rx in (b, c):
                got = rx.recv(timeout=5.0)
                assert got is not None and _same(got, f), (got, f)
            assert a.recv(timeout=0.0) is None                 # no echo of its own frames
        assert other.recv(timeout=0.0) is None                 # another channel hears nothing
    finally:
        for bus in (a, b, c, other):
            bus.shutdown()
    assert not list((root / "bench").iterdir())                # each node removed its announcement


def test_receive_own_messages_echoes_to_the_sender(root):
    a = can.Bus(interface="loopcan", channel="bench", receive_own_messages=True)
    try:
        f = can.Message(arbitration_id=0x70, data=b"\x01", is_extended_id=False)
        a.send(f)
        assert _same(a.recv(timeout=5.0), f)
    finally:
        a.shutdown()


ECHO = textwrap.dedent("""
    import sys, can
    bus = can.Bus(interface="loopcan", channel="bench")
    print("ready", flush=True)
    while True:
        m = bus.recv(timeout=30.0)
        if m is None or m.arbitration_id == 0x7FF:
            break
        bus.send(can.Message(arbitration_id=m.arbitration_id + 1, data=m.data, is_extended_id=False))
    bus.shutdown()
""")


def test_frames_cross_a_process_boundary_in_order(root):
    p = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    a = can.Bus(interface="loopcan", channel="bench")
    try:
        assert p.stdout.readline().strip() == "ready"
        got = []
        for i in range(500):
            a.send(can.Message(arbitration_id=0x100 + (i % 0x400), data=i.to_bytes(4, "little"), is_extended_id=False))
            m = a.recv(timeout=10.0)
            assert m is not None, f"no answer to frame {i}"
            got.append((m.arbitration_id, int.from_bytes(m.data, "little")))
        assert got == [(0x101 + (i % 0x400), i) for i in range(500)]
        a.send(can.Message(arbitration_id=0x7FF, is_extended_id=False))
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:
            p.kill()
        a.shutdown()


def test_a_killed_peer_is_forgotten_and_a_silent_one_never_blocks_the_sender(root):
    p = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    a = can.Bus(interface="loopcan", channel="bench", rescan=0.0)
    try:
        assert p.stdout.readline().strip() == "ready"
        os.kill(p.pid, signal.SIGKILL)                          # its announcement stays behind
        p.wait(timeout=30)
        assert len(list((root / "bench").iterdir())) == 2
        a.send(can.Message(arbitration_id=0x100, data=b"", is_extended_id=False))   # finds it dead
        assert list((root / "bench").iterdir()) == [a.path]
        silent = can.Bus(interface="loopcan", channel="bench", receive_buffer=4096)   # never reads
        try:
            probe = can.Message(arbitration_id=0x102, data=b"", is_extended_id=False)

            def heard():                                         # a sender sees a new node within 20 ms
                a.send(probe)
                return silent.recv(timeout=0.01) is not None
            assert wait_for(heard, timeout=10.0)
            while silent.recv(timeout=0.0) is not None:
                pass
            for i in range(20000):                              # far more than its queue holds
                a.send(can.Message(arbitration_id=0x100, data=b"\x00" * 8, is_extended_id=False))
            # send returned every time; what fitted is there, and the node counts what it missed (the
            # kernel's count rides on the frames queued after the drops, as SocketCAN's does)
            held = 0
            while silent.recv(timeout=0.0) is not None:
                held += 1
            assert 0 < held < 20000
            a.send(can.Message(arbitration_id=0x101, data=b"", is_extended_id=False))
            assert silent.recv(timeout=5.0).arbitration_id == 0x101
            assert silent.overruns == 20000 - held
        finally:
            silent.shutdown()
    finally:
        a.shutdown()


def test_a_bad_channel_is_a_clear_error(root):
    with pytest.raises(can.CanInitializationError, match="plain name"):
        can.Bus(interface="loopcan", channel="../x")
