"""A rosbag2 writer whose bag stays readable when the process dies: checkpoints.

The rosbags writer keeps the open MCAP chunk in memory (up to 1 MiB: about a second of a run)
and writes the summary, the footer and metadata.yaml only at close; its sqlite3 storage commits
only at close.  A recorder killed with ``kill -9``, or one whose disk fills up, then leaves a bag
with no metadata.yaml and a file that neither rosbags nor ``ros2 bag info`` opens.

:class:`BagWriter` checkpoints every ``period`` (0.25 s by default):

* MCAP: the file starts as a complete empty MCAP (the header, then a provisional end); at each
  checkpoint the open chunk is written, then a provisional end - DataEnd, a footer without a summary
  section, the closing magic - is appended and the file flushed.  That is a complete, unindexed
  MCAP file: readers scan it (rosbags does; so does the mcap library behind ``ros2 bag``).  The
  next chunk truncates the provisional end and writes over it; ``close()`` writes the full summary
  as usual.
* sqlite3: the transaction is committed (the database's journal keeps it consistent).
* metadata.yaml is rewritten (atomically: a temporary file, then a rename) with the counts so far.

So a killed recorder's bag holds everything up to one ``period`` before the end, and opens as it
is.  A write that fails (a full disk, a file size limit) raises :class:`BagFull` after the bag has
been cut back to its last checkpoint, which stays readable.  ``ehs_record.repair`` (``./ehs
bag-repair``) rebuilds the end of a bag whose writer died in the middle of a checkpoint.

metadata.yaml is rosbag2's version 8 with each topic's offered QoS profiles and ``ros_distro:
jazzy`` (the rosbags writer puts ``rosbags`` there), so ``ros2 bag play`` replays a latched topic
as latched.
"""
from __future__ import annotations

import binascii
import os
import sqlite3
import struct
import time
from io import BytesIO
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v8
from rosbags.rosbag2.storage_mcap import McapWriter, write_record, write_uint32, write_uint64
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

VERSION = 8
DISTRO = "jazzy"


class BagFull(OSError):
    """The bag could not be written (disk full, file size limit, I/O error); what was checkpointed
    before stays readable."""


def mcap_provisional_end() -> bytes:
    """DataEnd (crc 0), a footer with no summary section (summary_start = 0), the closing magic."""
    bio = BytesIO()
    rec = BytesIO()
    write_uint32(rec, 0)
    write_record(bio, 0x0F, rec)
    rec = BytesIO()
    write_uint64(rec, 0)
    write_uint64(rec, 0)
    write_uint32(rec, 0)
    write_record(bio, 0x02, rec)
    bio.write(b"\x89MCAP\x30\r\n")
    return bio.getvalue()


class CheckpointMcap(McapWriter):
    """rosbags' MCAP storage with :meth:`checkpoint`: the file is a complete (unindexed) MCAP after it."""

    def __init__(self, path, compression):
        super().__init__(path, compression)
        self.tail_at: int | None = None            # where the provisional end starts, while there is one
        # the first checkpoint: the header and a provisional end, so a write that fails before the
        # first timed checkpoint goes back to an empty, readable bag (there was nothing to go back to)
        self.checkpoint()

    def _cut_tail(self) -> None:
        if self.tail_at is not None:
            self.bio.seek(self.tail_at)
            self.bio.truncate()
            self.tail_at = None

    def close_chunk(self) -> None:
        """Write the chunk over the provisional end.  If that write fails (a full disk), the file goes back
        to the last checkpoint: the provisional end's position is kept for that before it is cut (it was
        lost before, and a chunk that failed half-written stayed as the file's end: "File end magic is
        invalid" - seen when the disk filled between two checkpoints)."""
        good = self.tail_at
        self._cut_tail()
        try:
            # rosbags writes the chunk's uncompressed_crc as 0 ("not computed"); the CRC-32 of its
            # records goes in afterwards, as the mcap library of the stock recorder writes it, so that a
            # reader (rosbags checks a non-zero one) and ./ehs bag-repair find a chunk that was damaged
            start = self.bio.tell()
            crc = binascii.crc32(self.chunk.bio.getvalue()) if self.compression in ("", "none") else 0
            super().close_chunk()
            if crc:
                end = self.bio.tell()
                self.bio.seek(start + 9 + 24)            # opcode, length; start, end, uncompressed size
                self.bio.write(struct.pack("<I", crc))
                self.bio.seek(end)
        except OSError:
            self.rescue(good)
            raise

    def checkpoint(self) -> None:
        good = self.tail_at
        try:
            if self.chunk.bio.tell():
                self.close_chunk()
            self._cut_tail()
            self.tail_at = self.bio.tell()
            self.bio.write(mcap_provisional_end())
            self.bio.flush()
        except OSError:
            self.rescue(good)
            raise

    def rescue(self, good: int | None) -> None:
        """After a failed write: back to the last checkpoint's end, which must fit (it did before).

        Works on the file descriptor, not the buffered file: the buffer still holds the bytes that
        did not fit, and any flush of it (a seek, a close) would fail again or leave a torn record
        after the checkpoint.  The buffer is dropped with the raw file's close; the storage's own
        close and abort are then no-ops."""
        try:
            fd = self.bio.fileno()
            if good is not None:
                os.ftruncate(fd, good)
                os.pwrite(fd, mcap_provisional_end(), good)
            self.tail_at = good
        except (OSError, ValueError):
            pass
        finally:
            raw = getattr(self.bio, "raw", None)
            try:
                (raw if raw is not None else self.bio).close()
            except OSError:
                pass

    def close(self, version, metadata):
        self._cut_tail()
        super().close(version, metadata)


class CheckpointSqlite(Sqlite3Writer):
    """rosbags' sqlite3 storage with :meth:`checkpoint`: a commit."""

    def checkpoint(self) -> None:
        try:
            self.conn.commit()
        except sqlite3.Error as e:
            raise OSError(f"sqlite3: {e}") from e


class _Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.SQLITE3: CheckpointSqlite, StoragePlugin.MCAP: CheckpointMcap}


class BagWriter:
    """A rosbag2 bag that is readable at every checkpoint (see the module docstring)."""

    def __init__(self, path: Path, storage: str = "mcap", period: float = 0.25):
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        self.path = Path(path)
        self.storage_name = storage
        self.period = period
        self.w = _Writer(self.path, version=VERSION, storage_plugin=plugin)
        self.custom: dict[str, str] = {}
        self.conns: list = []
        self.qos: dict[int, list] = {}
        self.counts: dict[int, int] = {}
        self.t_min = 2 ** 63 - 1
        self.t_max = 0
        self.last_checkpoint = 0.0
        self.failed = ""

    # --- set-up ----------------------------------------------------------------------------------
    def set_custom_data(self, key: str, value: str) -> None:
        self.custom[key] = value
        self.w.set_custom_data(key, value)

    def open(self) -> None:
        self.w.open()
        self.write_metadata()

    def add_connection(self, topic: str, msgtype: str, typestore, qos: list = ()):
        """A topic; ``qos`` the offered QoS profiles of its publishers (rosbags.interfaces.Qos)."""
        conn = self.w.add_connection(topic, msgtype, typestore=typestore, offered_qos_profiles=list(qos))
        self.conns.append(conn)
        self.qos[conn.id] = list(qos)
        self.counts[conn.id] = 0
        return conn

    # --- writing ----------------------------------------------------------------------------------
    def write(self, conn, timestamp: int, data) -> None:
        if self.failed:
            return
        try:
            self.w.write(conn, timestamp, data)
        except (OSError, sqlite3.Error) as e:
            self._fail(e)
        self.counts[conn.id] += 1
        if timestamp < self.t_min:
            self.t_min = timestamp
        if timestamp > self.t_max:
            self.t_max = timestamp

    def due(self, now: float | None = None) -> bool:
        return (time.monotonic() if now is None else now) - self.last_checkpoint >= self.period

    def checkpoint(self) -> None:
        """Make everything written so far durable and readable (storage, then metadata.yaml)."""
        if self.failed or self.w.storage is None:
            return
        self.last_checkpoint = time.monotonic()
        try:
            self.w.storage.checkpoint()
            self.write_metadata()
        except OSError as e:
            self._fail(e)

    def _fail(self, e: Exception) -> None:
        storage = self.w.storage
        if isinstance(storage, CheckpointMcap):
            storage.rescue(storage.tail_at)
        self.failed = f"cannot write {self.path}: {getattr(e, 'strerror', None) or e}"
        raise BagFull(self.failed) from e

    def close(self) -> None:
        """The full summary and the final metadata.yaml; after a failure, leave the last checkpoint."""
        if self.w.storage is None:
            return
        if self.failed:
            try:
                self.w.abort()           # the storage was already cut back to its last checkpoint
            except (OSError, sqlite3.Error):
                pass
            return
        try:
            self.w.close()
            self.write_metadata()
        except OSError as e:
            self.failed = f"cannot close {self.path}: {e.strerror or e}"
            raise BagFull(self.failed) from e

    # --- metadata.yaml ------------------------------------------------------------------------------
    def storage_file(self) -> str:
        return f"{self.path.name}.{'mcap' if self.storage_name == 'mcap' else 'db3'}"

    def metadata(self) -> dict:
        start = self.t_min if self.t_max else 0
        duration = max(0, self.t_max - self.t_min) if self.t_max else 0
        count = sum(self.counts.values())
        return {"rosbag2_bagfile_information": {
            "version": VERSION, "storage_identifier": self.storage_name,
            "relative_file_paths": [self.storage_file()],
            "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": c.topic, "type": c.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v8(self.qos[c.id]),
                                    "type_description_hash": c.digest},
                 "message_count": self.counts[c.id]} for c in self.conns],
            "compression_format": "", "compression_mode": "",
            "files": [{"path": self.storage_file(), "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": dict(self.custom) or None,
            "ros_distro": DISTRO}}

    def write_metadata(self) -> None:
        write_metadata(self.path, self.metadata())


def write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def write_metadata(bag: Path, md: dict) -> None:
    """``bag``/metadata.yaml, written atomically (a reader never sees half a file)."""
    import yaml
    write_atomically(bag / "metadata.yaml", yaml.safe_dump(md, default_flow_style=False, sort_keys=False))
