"""A bag's messages read straight from its storage file, for the bags the rosbags reader refuses.

A recorder killed with ``kill -9`` leaves (issue 36, item 10):

* an MCAP file without its end (no DataEnd, footer or closing magic): rosbags says "File end magic is
  invalid"; after ``ros2 bag reindex`` only metadata.yaml is new, the file is as it was;
* once its end is rebuilt (``./ehs bag-repair``) an *unindexed* MCAP, which rosbags reads only when
  its messages are in log-time order - the stock recorder writes them in arrival order per topic
  ("Unindexed MCAP messages are not in timestamp order");
* a sqlite3 database whose metadata.yaml (``ros2 bag reindex`` of a killed recording) lists
  ``files: []``, so that a reader of the metadata finds nothing.

Here the records are walked in file order (the MCAP specification's record layout: opcode, u64
length, content; Schema 0x03, Channel 0x04, Message 0x05, Chunk 0x06 holding records, DataEnd
0x0F) and a sqlite3 bag's ``topics`` and ``messages`` tables read directly.  Nothing needs an index
or a time order: the project's readers key every message by its sample number.  A compressed chunk
(an MCAP storage preset with zstd or lz4) is decompressed by the rosbags reader's own decompressors.
"""
from __future__ import annotations

import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"


class RawBagError(Exception):
    pass


@dataclass(frozen=True)
class Conn:
    """What the project's readers use of a rosbags Connection."""
    topic: str
    msgtype: str


@dataclass
class RawBag:
    conns: list                  # Conn, one per channel / topic
    messages: list               # (Conn, log time [ns], CDR bytes), in file order
    ended: bool                  # the storage file was closed by its writer (MCAP: DataEnd and magic)
    storage: str
    file: str
    damage: str = ""             # MCAP: where and why the intact part ends (the messages after it are not read)


def _u16(b, o):
    return struct.unpack_from("<H", b, o)[0]


def _u32(b, o):
    return struct.unpack_from("<I", b, o)[0]


def _u64(b, o):
    return struct.unpack_from("<Q", b, o)[0]


def _str(b, o):
    n = _u32(b, o)
    return bytes(b[o + 4:o + 4 + n]).decode(), o + 4 + n


def _records(b, start: int, end: int):
    """(opcode, content start, content end) of each complete record in b[start:end]."""
    pos = start
    while pos + 9 <= end:
        op, n = b[pos], _u64(b, pos + 1)
        if pos + 9 + n > end:
            return
        yield op, pos + 9, pos + 9 + n
        pos += 9 + n


def _decompress(comp: str, data: bytes, size: int, crc: int) -> bytes:
    """A compressed chunk, by the rosbags reader's own decompressors (lz4; zstd where the Python has it)."""
    from rosbags.rosbag2.storage_mcap import decompress
    try:
        return decompress(data, comp, size, crc)
    except Exception as e:  # noqa: BLE001 - rosbags' ReaderError, a missing zstd module
        raise RawBagError(f"a {comp}-compressed MCAP chunk cannot be read: {e}") from None


# the opcodes a data section may hold (MCAP specification: Header 0x01 .. DataEnd 0x0F); anything else
# where a record should start is damage (garbage over the file, a length field overwritten)
OPCODES = frozenset(range(0x01, 0x10))


@dataclass
class McapScan:
    """What the records of an MCAP file hold, walked once from the start (:func:`scan_mcap`)."""
    schemas: dict                # schema id -> message type name
    channels: dict               # channel id -> (topic, schema id, metadata {key: value})
    conns: dict                  # channel id -> Conn
    counts: dict                 # channel id -> complete messages
    messages: list               # (Conn, log time [ns], CDR bytes) in file order (keep_messages only)
    t_min: int
    t_max: int
    good_end: int                # where the last complete, undamaged data record ends (before DataEnd)
    ended: bool                  # DataEnd reached (the data section is complete)
    damage: str                  # why the walk stopped at damage ("" if it did not), and at which byte
    truncated: bool              # no damage, but the file ends inside a record (a writer killed mid-write)
    size: int


def scan_mcap(b, keep_messages: bool = True, name: str = "") -> McapScan:
    """Walk the records of an MCAP file in file order - the specification's layout: opcode, u64 length,
    content; Schema 0x03, Channel 0x04, Message 0x05, Chunk 0x06 holding records, DataEnd 0x0F - with no
    index and no time order.  The walk stops at the first record that is incomplete (a truncated file),
    at an opcode no data section holds, at a message of an undeclared channel, or at a chunk whose
    records fail the chunk's CRC-32 (where its writer computed one: the stock recorder's mcap library
    and ehs_record.bagwriter do); ``good_end`` is where the intact part ends, ``damage`` says why it
    stopped short.  One walker for the readers (:func:`read_mcap`) and ``./ehs bag-repair``."""
    import binascii
    if not bytes(b[:len(MAGIC)]) == MAGIC:
        raise RawBagError(f"{name or 'file'}: not an MCAP file (bad magic)")
    schemas, chans, counts, msgs = {}, {}, {}, []
    conns: dict = {}
    t = [2 ** 63 - 1, 0]
    good, ended, damage = len(MAGIC), False, ""

    def record(buf, op, s, e) -> str:
        if op not in OPCODES:
            return f"opcode 0x{op:02x}"
        if op == 0x03:
            schemas[_u16(buf, s)] = _str(buf, s + 2)[0]
        elif op == 0x04:
            cid, sid = _u16(buf, s), _u16(buf, s + 2)
            topic, o = _str(buf, s + 4)
            _enc, o = _str(buf, o)
            md, n_end = {}, o + 4 + _u32(buf, o)
            o += 4
            while o < n_end:
                k, o = _str(buf, o)
                v, o = _str(buf, o)
                md[k] = v
            chans[cid] = (topic, sid, md)
            conns[cid] = Conn(topic, schemas.get(sid, ""))
        elif op == 0x05:
            cid, ts = _u16(buf, s), _u64(buf, s + 6)
            if cid not in chans:                  # the spec puts a channel before its messages
                return f"a message of channel {cid}, which no Channel record declared"
            counts[cid] = counts.get(cid, 0) + 1
            t[0], t[1] = min(t[0], ts), max(t[1], ts)
            if keep_messages:
                msgs.append((conns[cid], ts, bytes(buf[s + 22:e])))
        return ""

    for op, s, e in _records(b, len(MAGIC), len(b)):
        try:
            if op == 0x0F:                        # DataEnd: the data section is complete (good_end: before it)
                ended = True
                break
            if op == 0x06:                        # Chunk: start, end, uncompressed size, crc, compression, records
                size, crc = _u64(b, s + 16), _u32(b, s + 24)
                comp, o = _str(b, s + 28)
                n = _u64(b, o)
                if o + 8 + n > e:
                    damage = "a chunk longer than its record"
                    break
                data = b[o + 8:o + 8 + n]
                if comp not in ("", "none"):
                    data = _decompress(comp, bytes(data), size, crc)
                elif crc and binascii.crc32(data) != crc:
                    damage = "a chunk whose records fail its CRC-32"
                    break
                before = (dict(counts), len(msgs), list(t))
                why = ""
                for op2, s2, e2 in _records(data, 0, len(data)):
                    why = record(data, op2, s2, e2)
                    if why:
                        break
                if why:                           # a chunk's messages are taken whole or not at all
                    counts = before[0]
                    del msgs[before[1]:]
                    t[:] = before[2]
                    damage = f"{why} in a chunk"
                    break
            else:
                why = record(b, op, s, e)
                if why:
                    damage = why
                    break
        except (struct.error, UnicodeDecodeError, IndexError) as ex:
            damage = f"a record that does not parse ({ex})"
            break
        good = e
    if damage:
        damage = f"{damage} at byte {good}"
    truncated = not ended and not damage and good < len(b)     # a record cut off where the file ends
    return McapScan(schemas, chans, conns, counts, msgs, t[0], t[1], good, ended, damage, truncated, len(b))


def read_mcap(path: Path) -> RawBag:
    b = path.read_bytes()
    sc = scan_mcap(b, name=path.name)
    # a truncated file is what a killed recorder leaves: its complete records are read.  Damage (a zeroed
    # tail, garbage, a chunk failing its CRC) ends the intact part: the messages before it are read, the
    # file is not called ended, and ``damage`` says where and why
    return RawBag(list(sc.conns.values()), sc.messages,
                  sc.ended and not sc.damage and bytes(b[-len(MAGIC):]) == MAGIC, "mcap", path.name, sc.damage)


def read_sqlite(path: Path) -> RawBag:
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        topics = {i: Conn(n, t) for i, n, t in con.execute("SELECT id, name, type FROM topics ORDER BY id")}
        msgs = [(topics[tid], t, bytes(data)) for tid, t, data in
                con.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id") if tid in topics]
    except sqlite3.DatabaseError as e:
        raise RawBagError(f"{path}: {e}") from None
    finally:
        con.close()
    return RawBag(list(topics.values()), msgs, True, "sqlite3", path.name)


def read(bag) -> RawBag:
    """The messages of a bag directory's one storage file (``*.mcap`` or ``*.db3``)."""
    p = Path(bag)
    files = sorted(p.glob("*.mcap")) + sorted(p.glob("*.db3"))
    if len(files) != 1:
        raise RawBagError(f"{p}: expected one .mcap or .db3 file, found {len(files)}")
    return read_mcap(files[0]) if files[0].suffix == ".mcap" else read_sqlite(files[0])


def mcap_unindexed(path: Path) -> bool:
    """The MCAP file ends in a footer without a summary section (summary_start 0): the rosbags reader
    then reads its messages only in log-time order."""
    size = path.stat().st_size
    if size < len(MAGIC) * 2 + 29:
        return False
    with open(path, "rb") as f:
        f.seek(size - 37)
        tail = f.read(37)
    if tail[-8:] != MAGIC or tail[0] != 0x02:          # Footer: opcode 0x02, length 20, summary_start, ...
        return False
    return _u64(tail, 9) == 0
