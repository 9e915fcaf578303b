"""./ehs bag-repair and ./ehs bag-check against generated damage (issue 31).

One bag written by the project's writer (ehs_record.bagwriter: 350 ControllerState samples, a
checkpoint every 100, closed with its summary) is damaged every way a crash, a disk or a careless
copy damages a file: cut at every record boundary (and one byte past it, and half-way into the
record), its tail zeroed, garbage written over its middle, its metadata.yaml missing or garbled,
its magic alone.  For each:

* bag-repair either repairs it - and then the bag holds samples 0 .. m-1 in order, nothing else,
  at least every sample that lay before the damage, with metadata.yaml counting them - or exits 2
  with the reason, and only when nothing before the damage could be kept.  Never exit 0 on a bag
  that stays unreadable.
* bag-check exits 0 only on a bag that holds every sample; 1 says CUT SHORT or MISSING; 2 says
  why it cannot read it.  Never a traceback.

Both run in this process (their ``main``), so a traceback is an error of the test.  The samples are
read back by the rosbags reader (a third-party implementation of MCAP and rosbag2), not only by the
project's own storage reader."""
import random
import shutil
from pathlib import Path

import pytest
import yaml

N = 350


def _write(bag: Path, crc: bool = True) -> None:
    from conftest import write_sample_bag
    write_sample_bag(bag, "mcap", N).close()
    if not crc:                                   # as a writer that computes none (rosbags' own) leaves it
        from ehs_record.rawbag import MAGIC, _records
        f = bag / "bag.mcap"
        b = bytearray(f.read_bytes())
        for op, s, _e in _records(b, len(MAGIC), len(b)):
            if op == 0x06:
                b[s + 24:s + 28] = b"\0\0\0\0"
        f.write_bytes(bytes(b))


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    bag = tmp_path_factory.mktemp("orig") / "bag"
    _write(bag)
    return bag


def _layout(bag: Path):
    """[(record start, record end, opcode, samples in the chunks that end by then)] of the file."""
    from ehs_record.rawbag import MAGIC, _records, _str, _u64
    b = (bag / "bag.mcap").read_bytes()
    out, before = [], 0
    for op, s, e in _records(b, len(MAGIC), len(b)):
        if op == 0x06:                            # uncompressed: the records follow the compression string
            _comp, o = _str(b, s + 28)
            before += sum(op2 == 0x05 for op2, _s2, _e2 in _records(b, o + 8, o + 8 + _u64(b, o)))
        out.append((s - 9, e, op, before))
    return b, out


def _kept_before(layout, offset: int) -> int:
    """Samples in the chunks wholly before ``offset`` (what a repair must keep)."""
    return max([n for _s, e, _op, n in layout if e <= offset], default=0)


def _samples(bag: Path) -> list:
    """The samples of the bag by the rosbags reader (the project's storage reader where rosbags refuses
    an unindexed file, as bag-check does)."""
    from ehs_record import bagio
    ts = bagio.typestore()
    _conns, msgs, _info = bagio.bag_messages(bag, lambda c: True)
    return [ts.deserialize_cdr(raw, c.msgtype).sample for c, _t, raw in msgs]


def _rosbags_samples(bag: Path) -> list:
    from rosbags.rosbag2 import Reader

    from ehs_record import bagio
    ts = bagio.typestore()
    with Reader(bag) as r:
        return [ts.deserialize_cdr(raw, c.msgtype).sample for c, _t, raw in r.messages()]


def _damages(original: Path):
    """(name, edit(bag dir), offset of the damage or None) for every generated damage."""
    b, layout = _layout(original)
    cases = []

    def cut(at):
        return lambda bag: (bag / "bag.mcap").write_bytes(b[:at])
    seen = set()
    for s, e, op, _n in layout:
        for at in (s, s + 1, (s + e) // 2):
            if 8 <= at < len(b) and at not in seen:
                seen.add(at)
                cases.append((f"cut at {at} (record 0x{op:02x} at {s})", cut(at), at))
    for k in (1, 9, 100, 1000, len(b) // 2):
        cases.append((f"last {k} bytes zeroed", lambda bag, k=k: (bag / "bag.mcap").write_bytes(
            b[:-k] + bytes(k)), len(b) - k))
    rnd = random.Random(31)
    for s, e, op, _n in layout:
        if op == 0x06:                            # garbage over a chunk's records, and over its header
            for at in (s + 9 + 40 + rnd.randrange(0, e - s - 60), s):
                junk = bytes(rnd.randrange(256) for _ in range(16))
                cases.append((f"garbage at {at} (chunk at {s})", lambda bag, at=at, j=junk: (
                    bag / "bag.mcap").write_bytes(b[:at] + j + b[at + 16:]), at))
    for name, text in (("missing", None), ("binary", b"\x00\xff\xfe"), ("not YAML", b"rosbag2: [unclosed"),
                       ("a list", b"- 1\n- 2\n"), ("a wrong mapping", b"rosbag2_bagfile_information: 3\n")):
        def meta(bag, text=text):
            if text is None:
                (bag / "metadata.yaml").unlink()
            else:
                (bag / "metadata.yaml").write_bytes(text)
        cases.append((f"metadata.yaml {name}", meta, None))
    cases.append(("the magic alone", lambda bag: (bag / "bag.mcap").write_bytes(b[:8]), 8))
    return layout, cases


def test_every_generated_damage_is_repaired_readable_or_refused_with_its_reason(original, tmp_path, capsys):
    from ehs_record import bagcheck, repair
    layout, cases = _damages(original)
    assert len(cases) > 60
    assert _rosbags_samples(original) == list(range(N))
    outcomes = {"repaired": 0, "refused": 0}
    for i, (name, edit, at) in enumerate(cases):
        bag = tmp_path / f"d{i}"
        shutil.copytree(original, bag)
        edit(bag)
        # bag-check on the damaged bag, before any repair
        code = bagcheck.main([str(bag)])
        out, err = capsys.readouterr()
        assert code in (0, 1, 2), (name, code)
        if code == 0:                             # "every sample is in the bag": it must be so
            assert _samples(bag) == list(range(N)), name
        elif code == 1:
            assert "CUT SHORT" in out or "MISSING" in out, (name, out)
        else:
            assert "ehs bag-check:" in err and len(err.strip()) > 20, (name, err)
        # bag-repair
        code = repair.main([str(bag)])
        out, err = capsys.readouterr()
        must_keep = N if at is None else _kept_before(layout, at)
        if code == 0:
            outcomes["repaired"] += 1
            got = _samples(bag)
            assert got == list(range(len(got))), (name, got[:5], got[-5:])    # samples 0 .. m-1, nothing else
            assert len(got) >= must_keep, (name, len(got), must_keep)
            md = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            assert md["message_count"] == len(got), name
            assert _rosbags_samples(bag) == got, name                          # the third-party reader agrees
            # and bag-check now reads it: complete or cut, never unreadable
            assert bagcheck.main([str(bag)]) in (0, 1), name
            capsys.readouterr()
        else:
            outcomes["refused"] += 1
            assert code == 2 and "ehs bag-repair:" in err, (name, code, out, err)
            assert must_keep == 0, (name, err)    # refused only when nothing before the damage was whole
        kept = list(bag.glob("bag.mcap.cut-at-*"))
        if kept:                                  # what was cut at damage is kept beside the bag
            assert "kept as" in out, (name, out)
    print(f"\n{len(cases)} damaged bags: {outcomes}")
    assert outcomes["repaired"] > 50 and outcomes["refused"] >= 1


def test_a_chunk_damaged_inside_is_found_by_its_crc_and_cut_there(original, tmp_path, capsys):
    """Garbage over a chunk's message bytes leaves every record length intact: only the chunk's CRC-32
    shows it.  The writer computes it (rosbags writes 0); repair cuts at that chunk and keeps the bytes
    it cut; the readers refuse nothing before it and read nothing after it."""
    from ehs_record import repair
    from ehs_record.rawbag import scan_mcap
    b, layout = _layout(original)
    chunks = [(s, e, n) for s, e, op, n in layout if op == 0x06]
    assert len(chunks) == 4 and all(scan_mcap(b).counts)
    s, e, _n = chunks[2]                          # the third chunk: samples 200-299
    at = e - 30                                   # inside its last message's bytes
    bag = tmp_path / "bag"
    shutil.copytree(original, bag)
    (bag / "bag.mcap").write_bytes(b[:at] + b"\xa5" * 8 + b[at + 8:])
    sc = scan_mcap((bag / "bag.mcap").read_bytes(), keep_messages=False)
    assert "CRC-32" in sc.damage and sc.good_end == s, sc.damage
    assert repair.main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert "CRC-32" in out and "kept as" in out, out
    assert _rosbags_samples(bag) == list(range(200))
    assert (bag / f"bag.mcap.cut-at-{s}").read_bytes() == (b[:at] + b"\xa5" * 8 + b[at + 8:])[s:]


def test_a_bag_without_chunk_crcs_damaged_inside_gives_no_traceback(tmp_path, capsys):
    """A writer that computes no CRC (crc 0: rosbags' own) leaves garbage inside a chunk undetectable by
    the file's structure: bag-repair and bag-check must still end with an exit code, never a
    traceback."""
    from ehs_record import bagcheck, repair
    bag0 = tmp_path / "src" / "bag"
    _write(bag0, crc=False)
    b, layout = _layout(bag0)
    rnd = random.Random(7)
    for i, (s, e, op, _n) in enumerate(layout):
        if op != 0x06:
            continue
        bag = tmp_path / f"d{i}"
        shutil.copytree(bag0, bag)
        at = s + 9 + 40 + rnd.randrange(0, e - s - 60)
        (bag / "bag.mcap").write_bytes(b[:at] + bytes(rnd.randrange(256) for _ in range(16)) + b[at + 16:])
        assert bagcheck.main([str(bag)]) in (0, 1, 2)
        assert repair.main([str(bag)]) in (0, 2)
        capsys.readouterr()
