"""Repair a bag whose writer died: ``./ehs bag-repair BAG [BAG ...]`` (as ``ros2 bag reindex``).

The recorder's checkpoints (ehs_record.bagwriter) keep a bag readable after ``kill -9``; this
rebuilds the bag's end when the writer died *during* a write, or when another writer left no
end at all:

* MCAP: the records are walked from the start (ehs_record.rawbag.scan_mcap); the file is cut after
  the last complete, intact record (a half-written chunk is dropped; so is everything from the
  first damage on: a zeroed tail, garbage where a record should start, a message of an undeclared
  channel, a chunk that fails its CRC-32) and a provisional end (DataEnd, a footer without
  summary, the magic) is appended, so the file is a complete unindexed MCAP again.  Damaged bytes
  cut are kept beside it (``<file>.cut-at-<offset>``), so nothing is lost without a trace;
* sqlite3: opening the database with write access rolls back an interrupted transaction;
* metadata.yaml is rewritten from what the storage holds: every channel's message count and
  the time range (topic types, hashes and QoS are kept from the old metadata.yaml where there is
  one, else read from the MCAP channels or the sqlite topics table).

The report says what was cut and how many messages the bag holds.  A bag from which nothing can be
recovered (the magic alone, no complete message), or that the project's reader still cannot read
whole afterwards, is exit 2 with the reason: never "repaired" while it stays unreadable.
"""
from __future__ import annotations

import argparse
import sqlite3
import sys
from pathlib import Path

from .bagwriter import DISTRO, VERSION, mcap_provisional_end, write_metadata
from .rawbag import MAGIC, RawBagError, scan_mcap


class RepairError(Exception):
    pass


def _metadata(path: Path, storage: str, file: str, topics: list, t_min: int, t_max: int) -> dict:
    """rosbag2 metadata (version 8) from what the storage holds; ``topics`` [(metadata, count)]."""
    import yaml
    old = {}
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        old = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in info.get("topics_with_message_count", [])}
        custom = info.get("custom_data")
    except Exception:  # noqa: BLE001 - no, or an unreadable, metadata.yaml: rebuilt from the storage alone
        custom = None
    count = sum(c for _, c in topics)
    start = t_min if count else 0
    duration = max(0, t_max - t_min) if count else 0
    return {"rosbag2_bagfile_information": {
        "version": VERSION, "storage_identifier": storage, "relative_file_paths": [file],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [{"topic_metadata": {**meta, **old.get(meta["name"], {})}, "message_count": c}
                                      for meta, c in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": file, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": custom, "ros_distro": DISTRO}}


def repair(path) -> dict:
    """Repair one bag directory in place; returns a report."""
    path = Path(path)
    if not path.is_dir():
        raise RepairError(f"{path}: not a bag directory")
    mcaps, dbs = sorted(path.glob("*.mcap")), sorted(path.glob("*.db3"))
    if len(mcaps) + len(dbs) != 1:
        raise RepairError(f"{path}: expected one .mcap or .db3 file, found {len(mcaps) + len(dbs)}")
    if mcaps:
        f = mcaps[0]
        b = f.read_bytes()
        try:
            scan = scan_mcap(b, keep_messages=False, name=f.name)
        except RawBagError as e:
            raise RepairError(str(e)) from None
        if not scan.counts:
            # nothing to recover (issue 31: the 8-byte magic alone was "repaired" with exit 0 and stayed
            # unreadable); the file is left as it is
            raise RepairError(f"{f.name}: no complete message in its {len(b)} bytes "
                              f"({len(scan.channels)} channel(s) declared"
                              + (f"; damaged: {scan.damage}" if scan.damage else "") + "): nothing to recover")
        cut, kept = 0, ""
        if scan.damage or not (scan.ended and b.endswith(MAGIC)):
            # after the last intact record (a half-written record, a zeroed tail, garbage, a chunk failing
            # its CRC): cut, and a provisional end appended.  What is cut is kept beside the bag unless it
            # is only zeroes or a summary (nothing of a message is lost without a trace)
            cut = len(b) - scan.good_end
            rest = b[scan.good_end:]
            if scan.damage and rest.strip(b"\0"):
                kept = f"{f.name}.cut-at-{scan.good_end}"
                (path / kept).write_bytes(rest)
            with open(f, "r+b") as fh:
                fh.truncate(scan.good_end)
                fh.seek(scan.good_end)
                fh.write(mcap_provisional_end())
        topics = []
        for cid, (topic, sid, md) in sorted(scan.channels.items()):
            meta = {"name": topic, "type": scan.schemas.get(sid, ""), "serialization_format": "cdr",
                    "offered_qos_profiles": md.get("offered_qos_profiles", ""), "type_description_hash": ""}
            topics.append((meta, scan.counts.get(cid, 0)))
        write_metadata(path, _metadata(path, "mcap", f.name, topics, scan.t_min, scan.t_max))
        _check_readable(path)
        return {"bag": str(path), "storage": "mcap", "bytes_cut": cut, "had_end": scan.ended,
                "damage": scan.damage, "kept": kept, "messages": sum(c for _, c in topics)}
    f = dbs[0]
    con = sqlite3.connect(str(f))           # with write access: an interrupted transaction rolls back
    try:
        rows = con.execute("SELECT id, name, type, serialization_format, offered_qos_profiles, "
                           "type_description_hash FROM topics ORDER BY id").fetchall()
        counts = dict(con.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall())
        t_min, t_max = con.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
    finally:
        con.close()
    topics = [({"name": n, "type": t, "serialization_format": sf, "offered_qos_profiles": q or "",
                "type_description_hash": h or ""}, counts.get(i, 0)) for i, n, t, sf, q, h in rows]
    if not counts:
        raise RepairError(f"{f.name}: no message in its {len(rows)} topic(s): nothing to recover")
    write_metadata(path, _metadata(path, "sqlite3", f.name, topics, t_min or 0, t_max or 0))
    _check_readable(path)
    return {"bag": str(path), "storage": "sqlite3", "bytes_cut": 0, "messages": sum(c for _, c in topics)}


def _check_readable(path: Path) -> None:
    """Never "repaired" on a bag that stays unreadable: the project's own reader must read it back."""
    from .rawbag import RawBagError, read
    try:
        raw = read(path)
    except (RawBagError, OSError, ValueError, KeyError, sqlite3.Error) as e:
        raise RepairError(f"repaired, but still unreadable: {e}") from None
    if raw.damage or not raw.ended:
        raise RepairError(f"repaired, but still damaged: {raw.damage or 'no end'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs bag-repair", description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", help="rosbag2 bag directories")
    a = ap.parse_args(argv)
    code = 0
    for b in a.bags:
        try:
            r = repair(b)
        except (RepairError, OSError, sqlite3.Error) as e:
            print(f"ehs bag-repair: {b}: {e}", file=sys.stderr)
            code = 2
            continue
        cut = ""
        if r.get("damage"):
            cut = f", {r['bytes_cut']} bytes cut at the damage ({r['damage']})" + \
                (f", kept as {r['kept']}" if r.get("kept") else "")
        elif r["bytes_cut"]:
            cut = f", {r['bytes_cut']} bytes of an unfinished write cut"
        print(f"{r['bag']}: {r['storage']}, {r['messages']} messages{cut}; metadata.yaml rewritten")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
