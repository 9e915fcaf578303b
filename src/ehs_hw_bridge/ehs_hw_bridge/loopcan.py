"""python-can interface ``loopcan``: a CAN bus between the processes of one machine, over UDP on
the loopback interface (127.0.0.1 only).

    can.Bus(interface="loopcan", channel="ehs_bench")          # in every process on the bus

Why: python-can's ``virtual`` bus joins only the buses of one process, this machine has no vcan
(no kernel modules), and nothing here may leave the machine (never multicast, which rules out
python-can's ``udp_multicast``).  On a Linux PC, use vcan or a real adapter (``socketcan``); the
bridge and the board meet there exactly as they do here.

How it works: every bus binds a UDP socket on 127.0.0.1 (an ephemeral port) and announces it as
an empty file ``<pid>-<port>`` in the channel's directory (``$EHS_LOOPCAN_DIR``, else
``$XDG_RUNTIME_DIR/ehs-loopcan``, else ``/tmp/ehs-loopcan-<uid>``; one sub-directory per
channel, mode 0700).  ``send`` writes the frame to every other port announced there (a CAN frame
reaches every node); ``recv`` reads its own socket.  No server process: the kernel carries each
frame (a few microseconds), and nothing dies with a third process.  A sender looks at the
directory at most every 20 ms (a node that joins misses at most that much traffic).  A frame is 8 bytes of header
(arbitration id, flags, DLC) and its data.

Unix datagram sockets were the first choice and were measured: their receive queue holds
``net.unix.max_dgram_qlen`` datagrams, 10 by default - 5 samples of the board, so a 5-ms stall of
the bridge lost frames (7 samples in 20 s here).  A UDP socket's queue is bounded by its receive
buffer (``SO_RCVBUF``, up to ``net.core.rmem_max``): ~270 frames at the default 208 KiB.

What a real bus has and this has not: arbitration (frames of two senders interleave in no defined
order; each sender's frames stay in order), error frames, bus-off, bitrate.  A node whose queue is
full misses the frame, as on an overrun: the kernel counts it, and the receiving node reports the
count as ``overruns`` (SO_RXQ_OVFL, as SocketCAN reports its drops).  A node that died leaves its file: a scan that finds its
process gone removes it (scans run when the directory changes and every ``rescan`` seconds).
Registered with python-can as the ``can.interface`` entry point ``loopcan``.
"""
from __future__ import annotations

import errno
import os
import socket
import struct
import tempfile
import time
from pathlib import Path

import can

from ehs_runtime.rt import pid_alive

HOST = "127.0.0.1"
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)     # Linux: the socket's count of datagrams dropped
_OVFL = struct.Struct("=I")
DIR_POLL = 0.02                          # s: how often a sender looks for new nodes (a joining node
#                                          misses at most this much of the traffic; a board streams on)
_HDR = struct.Struct("<IBB2x")          # arbitration id, flags, dlc
_EXT, _RTR, _ERR, _FD, _BRS, _ESI = 1, 2, 4, 8, 16, 32


def default_root() -> Path:
    if os.environ.get("EHS_LOOPCAN_DIR"):
        return Path(os.environ["EHS_LOOPCAN_DIR"])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / "ehs-loopcan"
    return Path(tempfile.gettempdir()) / f"ehs-loopcan-{os.getuid()}"


def encode(msg: can.Message) -> bytes:
    flags = ((_EXT if msg.is_extended_id else 0) | (_RTR if msg.is_remote_frame else 0)
             | (_ERR if msg.is_error_frame else 0) | (_FD if msg.is_fd else 0)
             | (_BRS if msg.bitrate_switch else 0) | (_ESI if msg.error_state_indicator else 0))
    return _HDR.pack(msg.arbitration_id, flags, msg.dlc) + bytes(msg.data or b"")


def decode(b: bytes, channel: str, timestamp: float) -> can.Message:
    arb, flags, dlc = _HDR.unpack_from(b)
    return can.Message(timestamp=timestamp, arbitration_id=arb, is_extended_id=bool(flags & _EXT),
                       is_remote_frame=bool(flags & _RTR), is_error_frame=bool(flags & _ERR),
                       is_fd=bool(flags & _FD), bitrate_switch=bool(flags & _BRS),
                       error_state_indicator=bool(flags & _ESI), dlc=dlc, data=b[_HDR.size:],
                       channel=channel, check=False)


class LoopCanBus(can.BusABC):
    """One node on the ``loopcan`` channel ``channel`` (see the module docstring)."""

    def __init__(self, channel: str = "ehs_bench", receive_own_messages: bool = False, root: str | None = None,
                 receive_buffer: int = 1 << 20, rescan: float = 1.0, **kwargs):
        name = str(channel)
        if not name or "/" in name or name in (".", ".."):
            raise can.CanInitializationError(f"loopcan: channel {name!r} must be a plain name")
        self.channel = name
        self.channel_info = f"loopcan channel {name}"
        self.receive_own_messages = receive_own_messages
        self.dir = (Path(root) if root else default_root()) / name
        self.rescan = rescan
        try:
            self.dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as e:
            raise can.CanInitializationError(f"loopcan: cannot create {self.dir}: {e.strerror}") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
            self.sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
            self.sock.bind((HOST, 0))
        except OSError as e:
            self.sock.close()
            raise can.CanInitializationError(f"loopcan: cannot bind a UDP socket on {HOST}: {e.strerror}") from None
        self.port = self.sock.getsockname()[1]
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.setblocking(False)                    # a full peer misses the frame; the sender never waits
        self.path = self.dir / f"{os.getpid()}-{self.port}"
        self.path.touch()
        self.overruns = 0                             # frames for this node dropped: its queue was full
        self.send_errors = 0                          # frames a peer could not be sent (it just went)
        self._anc = socket.CMSG_SPACE(_OVFL.size)
        self._peers: list = []
        self._dir_mtime = None
        self._next_scan = 0.0
        self._next_check = 0.0
        self._closed = False
        super().__init__(channel=name, **kwargs)

    # --- peers: the other nodes announced in the channel's directory
    def _scan(self) -> list:
        now = time.monotonic()
        if now < self._next_check:                    # a stat per frame cost ~4 us of the loop's tick
            return self._peers
        self._next_check = now + DIR_POLL
        try:
            mtime = os.stat(self.dir).st_mtime_ns
        except FileNotFoundError:
            return []
        if mtime == self._dir_mtime and now < self._next_scan:
            return self._peers
        self._dir_mtime, self._next_scan = mtime, now + self.rescan
        peers = []
        for f in self.dir.iterdir():
            try:
                pid, port = (int(v) for v in f.name.split("-"))
            except ValueError:
                continue
            if f == self.path:
                continue
            if not pid_alive(pid):                      # its process died without shutting the bus
                try:
                    f.unlink()
                except FileNotFoundError:
                    pass
                continue
            peers.append((HOST, port))
        self._peers = peers
        return peers

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._closed:
            raise can.CanOperationError("loopcan: the bus is shut down")
        data = encode(msg)
        for peer in self._scan():
            try:
                self.tx.sendto(data, peer)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                self.send_errors += 1                   # the peer just went (its queue full is its overrun)
            except OSError as e:
                if e.errno in (errno.ENOBUFS, errno.EAGAIN):
                    self.send_errors += 1
                else:
                    raise can.CanOperationError(f"loopcan: send to port {peer[1]}: {e.strerror}") from None
        if self.receive_own_messages:
            try:
                self.tx.sendto(data, (HOST, self.port))
            except OSError:
                self.send_errors += 1

    def _recv_internal(self, timeout: float | None):
        if self._closed:
            raise can.CanOperationError("loopcan: the bus is shut down")
        self.sock.settimeout(timeout)
        try:
            b, anc, _flags, _addr = self.sock.recvmsg(_HDR.size + 64, self._anc)
        except (socket.timeout, BlockingIOError):
            return None, False
        except OSError as e:
            if self._closed:
                return None, False
            raise can.CanOperationError(f"loopcan: receive: {e.strerror}") from None
        for level, kind, v in anc:
            if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(v) >= _OVFL.size:
                self.overruns = _OVFL.unpack_from(v)[0]   # the kernel's running total
        return decode(b, self.channel, time.time()), False

    def fileno(self) -> int:
        return self.sock.fileno()

    def shutdown(self) -> None:
        if self._closed:
            return
        self._closed = True
        super().shutdown()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
        for s in (self.sock, self.tx):
            s.close()

    @staticmethod
    def _detect_available_configs():
        root = default_root()
        return [{"interface": "loopcan", "channel": p.name} for p in root.iterdir()] if root.is_dir() else []
