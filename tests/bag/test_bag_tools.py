"""bag_reader, bag info and bag repair on this project's bags and on bags of other
writers (mcap_ros2 with LZ4 and without chunks, rosbags' own writer), checked
against independent readers (the mcap library, rosbags)."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as McapRos2Writer
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from gear_whine_ros.bag.bag_info import info
from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.bag.mcap_reader import read_mcap
from gear_whine_ros.bag.raw_writer import RawBagWriter
from gear_whine_ros.bag.repair import repair
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.run_config import RECORDED_BY_NAME
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics.parameters import RigParameters


def _simulated(path: Path, duration: float = 0.15) -> Path:
    simulate(RigParameters(), duration, out=path, progress=False)
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _simulated(tmp_path_factory.mktemp("tools") / "rig")


def _independent_count(mcap: Path) -> tuple[int, int]:
    """Messages as the mcap library (CRCs validated) and rosbags count them."""
    with mcap.open("rb") as f:
        n_mcap = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    with AnyReader([mcap.parent], default_typestore=TYPESTORE) as reader:
        n_rosbags = sum(1 for _ in reader.messages())
    return n_mcap, n_rosbags


def test_written_bags_carry_crcs_that_an_independent_reader_validates(bag: Path) -> None:
    m = read_mcap(bag / "rig.mcap")
    assert m.finished and len(m.chunks) >= 2
    assert _independent_count(bag / "rig.mcap") == (len(m.data), len(m.data))


def test_bag_info_lists_duration_topics_and_counts(bag: Path) -> None:
    text, complete = info(bag)
    assert complete
    assert "Duration:          0.149900000s" in text
    assert "Messages:          13501" in text  # 9 topics x 1500 ticks, /rig/config once
    assert "Topic: /rig/encoder" in text and "Count: 1500" in text
    assert "Topic: /rig/config" in text and "Count: 1 " in text
    assert "Type: sensor_msgs/msg/JointState" in text


@pytest.mark.parametrize("keep", [0.35, 0.7, 0.999])
def test_repair_of_a_cut_bag_keeps_every_complete_chunk(bag: Path, tmp_path: Path,
                                                        keep: float) -> None:
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    (cut / "metadata.yaml").unlink()  # a killed recorder leaves none
    data = (bag / "rig.mcap").read_bytes()
    (cut / "rig.mcap").write_bytes(data[: int(len(data) * keep)])
    salvage = read_mcap(cut / "rig.mcap", strict=False)
    text, complete = info(cut)
    assert not complete and "NOT INTACT" in text and "bag repair" in text
    with pytest.raises(InputFileError, match="repair"):
        read_rig_bag(cut)
    result = repair(cut)
    assert result.messages == len(salvage.data) > 0
    repaired = read_bag(cut)  # strict now: summary, CRCs and metadata.yaml all agree
    assert len(repaired.data) == len(salvage.data)
    assert _independent_count(cut / "rig.mcap") == (len(salvage.data), len(salvage.data))
    original = read_bag(bag)
    for topic in repaired.topics:  # a prefix of the original, message for message
        got, want = repaired.indices(topic), original.indices(topic)[: len(repaired.indices(topic))]
        assert [repaired.data[i] for i in got] == [original.data[i] for i in want]
    assert repair(cut).repaired == []  # a second repair has nothing to do


def test_repair_refuses_what_holds_nothing(tmp_path: Path, bag: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "empty.mcap").write_bytes((bag / "rig.mcap").read_bytes()[:30])
    with pytest.raises(InputFileError, match="nothing to recover"):
        repair(empty)
    with pytest.raises(InputFileError, match="not found"):
        repair(tmp_path / "absent")


def test_bags_of_other_writers_read_the_same(tmp_path: Path) -> None:
    times = [1_000_000_000 + 10_000_000 * k for k in range(40)]
    expected = [TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data=f"m{k}"),
                                        "std_msgs/msg/String") for k in range(40)]
    for compression, chunked in ((CompressionType.LZ4, True), (CompressionType.NONE, False)):
        path = tmp_path / f"mcap_ros2_{compression.name}.mcap"
        with path.open("wb") as f:
            w = McapRos2Writer(f, compression=compression, chunk_size=1 if chunked else 2**30)
            schema = w.register_msgdef("std_msgs/msg/String", "string data")
            for k, t in enumerate(times):
                w.write_message("/chatter", schema, {"data": f"m{k}"}, log_time=t)
            w.finish()
        b = read_bag(path)
        assert b.time_ns.tolist() == times and b.data == expected
    rosbags_dir = tmp_path / "rosbags_plain"
    with Writer(rosbags_dir, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=TYPESTORE)
        for t, raw in zip(times, expected, strict=True):
            w.write(conn, t, raw)
    b = read_bag(rosbags_dir)  # no CRCs from this writer: 0 means "not computed"
    assert b.time_ns.tolist() == times and b.data == expected
    assert b.topics["/chatter"].msgtype == "std_msgs/msg/String"


def test_a_sqlite_bag_and_an_edited_metadata_are_refused(bag: Path, tmp_path: Path) -> None:
    edited = tmp_path / "edited"
    shutil.copytree(bag, edited)
    text = (edited / "metadata.yaml").read_text()
    (edited / "metadata.yaml").write_text(text.replace("message_count: 1500", "message_count: 1499",
                                                       1))
    with pytest.raises(InputFileError, match="lists 1499 messages"):
        read_bag(edited)
    (edited / "metadata.yaml").write_text(text.replace("storage_identifier: mcap",
                                                       "storage_identifier: sqlite3"))
    with pytest.raises(InputFileError, match="only mcap"):
        read_bag(edited)


@pytest.mark.slow
def test_wrong_types_missing_topics_and_empty_bags_are_one_line_errors(tmp_path: Path) -> None:
    wrong = tmp_path / "wrong"
    with Writer(wrong, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/rig/encoder", "std_msgs/msg/String", typestore=TYPESTORE)
        w.write(conn, 1, TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data="x"),
                                                 "std_msgs/msg/String"))
    empty = tmp_path / "empty"
    with Writer(empty, version=9, storage_plugin=StoragePlugin.MCAP):
        pass
    # Every topic there, one of them of another type.
    mistyped = tmp_path / "mistyped"
    source = read_bag(_simulated(tmp_path / "source"))
    specs = {t: RECORDED_BY_NAME[t] for t in source.topic_names}
    specs["/drive/torque_ripple"] = dataclasses.replace(
        specs["/drive/torque_ripple"], msgtype="geometry_msgs/msg/AccelStamped")
    with RawBagWriter(mistyped, tuple(specs.values())) as writer:
        for i in range(len(source.data)):
            writer.write(source.topic_names[source.topic_of[i]], int(source.time_ns[i]),
                         source.data[i])
    for path, message in ((wrong, "missing topic"), (empty, "empty"),
                          (mistyped, "/drive/torque_ripple is geometry_msgs/msg/AccelStamped, "
                                     "not geometry_msgs/msg/WrenchStamped")):
        run = subprocess.run([sys.executable, "-m", "gear_whine_ros", "analyze", str(path)],
                             capture_output=True, text=True, timeout=120, check=False)
        assert run.returncode == 2
        assert len(run.stderr.strip().splitlines()) == 1 and message in run.stderr, run.stderr


def test_bag_info_and_repair_commands(bag: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    data = (cut / "rig.mcap").read_bytes()
    (cut / "rig.mcap").write_bytes(data[: len(data) * 2 // 3])

    def gear_whine(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "gear_whine_ros", *args],
                              capture_output=True, text=True, timeout=120, check=False)

    assert gear_whine("bag", "info", str(cut)).returncode == 1
    fixed = gear_whine("bag", "repair", str(cut))
    assert fixed.returncode == 0 and "repaired rig.mcap" in fixed.stdout
    after = gear_whine("bag", "info", str(cut))
    assert after.returncode == 0 and "State:             complete" in after.stdout
    counts = {line.split("Topic: ")[1].split()[0]: int(line.split("Count: ")[1].split(" ")[0])
              for line in after.stdout.splitlines() if "Count:" in line}
    assert counts.pop("/rig/config") == 1  # the settings, in the first chunk, are kept
    ticks = np.array(list(counts.values()))
    assert len(ticks) == 9 and np.all(ticks == ticks[0]) and ticks[0] > 0


def test_repair_skips_a_damaged_chunk_and_keeps_the_chunks_after_it(bag: Path,
                                                                   tmp_path: Path) -> None:
    damaged = tmp_path / "damaged"
    shutil.copytree(bag, damaged)
    m = read_mcap(bag / "rig.mcap")
    second = m.chunks[1]
    data = bytearray((bag / "rig.mcap").read_bytes())
    data[second.start + second.length // 2] ^= 0x55  # inside its compressed records
    (damaged / "rig.mcap").write_bytes(bytes(data))
    with pytest.raises(InputFileError, match="chunk"):
        read_bag(damaged)
    result = repair(damaged)
    lost = second.last - second.first
    assert result.messages == len(m.data) - lost
    repaired = read_bag(damaged)
    original = read_bag(bag)
    assert set(repaired.time_ns.tolist()) < set(original.time_ns.tolist())
    assert repaired.time_ns.max() == original.time_ns.max()  # the chunks after it are there
    assert "rig.mcap" in result.repaired and "metadata.yaml" in result.repaired
    assert (damaged / "rig.mcap.orig").exists() and (damaged / "metadata.yaml.orig").exists()
    assert _independent_count(damaged / "rig.mcap") == (len(repaired.data), len(repaired.data))


def _plain_bag(plain: Path, version: int) -> Path:
    """A bag of rosbags' own writer (no CRCs): 1000 strings of 3000 bytes, several chunks
    of 1 MiB, on /chatter."""
    with Writer(plain, version=version, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=TYPESTORE)
        raw = TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data="x" * 3000),
                                      "std_msgs/msg/String")
        for k in range(1000):
            w.write(conn, k, raw)
    return plain


def test_indexes_are_checked_against_the_data_without_crcs(tmp_path: Path) -> None:
    # rosbags' own writer computes no CRCs: the indexes must still agree with the data.
    plain = _plain_bag(tmp_path / "plain", version=9)
    m = read_mcap(plain / "plain.mcap")
    assert len(m.chunks) >= 2
    data = (plain / "plain.mcap").read_bytes()
    # The chunk index of the second chunk points one byte off.
    import struct

    target = struct.pack("<Q", m.chunks[1].start)
    at = data.rindex(target)  # in the summary's chunk index
    (plain / "plain.mcap").write_bytes(data[:at] + struct.pack("<Q", m.chunks[1].start + 1)
                                       + data[at + 8 :])
    with pytest.raises(InputFileError, match="chunk index does not match"):
        read_bag(plain)
    assert repair(plain).repaired  # rebuilt with indexes that match
    assert len(read_bag(plain).data) == 1000


def test_a_chunk_that_decompresses_beyond_its_stated_size_is_refused(tmp_path: Path) -> None:
    import struct
    import tracemalloc
    import zlib

    import zstandard  # an independent compressor; the reader decompresses with backports.zstd

    from gear_whine_ros.bag.repair import _record, _string

    big = zstandard.ZstdCompressor().compress(b"\0" * 50_000_000)  # a few kB, 50 MB inside
    chunk = (struct.pack("<QQQI", 0, 0, 100, 0) + _string("zstd")
             + struct.pack("<Q", len(big)) + big)
    header = _record(0x01, _string("ros2") + _string("test"))
    body = b"\x89MCAP0\r\n" + header + _record(0x06, chunk)
    path = tmp_path / "bomb.mcap"
    path.write_bytes(body + _record(0x0F, struct.pack("<I", zlib.crc32(body))))
    tracemalloc.start()
    try:
        with pytest.raises(InputFileError, match="decompresses to more than 100 bytes"):
            read_mcap(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4_000_000  # [bytes] the output stops at 101 bytes, not at 50 MB


def _definitions_before_the_first_chunk(data: bytes) -> list[tuple[int, int]]:
    """(opcode, offset) of the schema and channel records before the first chunk."""
    import struct

    pos, out = 8, []
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            return out
        if op in (0x03, 0x04):
            out.append((op, pos))
        pos += 9 + length


def _topics(path: Path) -> dict[str, str]:
    bag = read_bag(path)
    return {t.name: t.msgtype for t in bag.topics.values()}


@pytest.mark.parametrize("cut", [False, True])
@pytest.mark.parametrize("field", ["topic", "schema id", "channel id", "length"])
def test_a_damaged_definition_before_the_first_chunk_is_repaired_from_its_copies(
        bag: Path, tmp_path: Path, field: str, cut: bool) -> None:
    """A flipped bit in the first channel record: its copies (in every chunk, and in the
    summary) say what it was; the repaired bag has the original's topics and types."""
    data = bytearray((bag / "rig.mcap").read_bytes())
    at = next(pos for op, pos in _definitions_before_the_first_chunk(bytes(data)) if op == 0x04)
    body = at + 9  # channel id (2), schema id (2), topic length (4), topic
    assert data[body + 8 : body + 12] == b"/rig"
    flip = {"topic": (body + 10, 0x01),  # /rig/encoder -> /rhg/encoder
            "schema id": (body + 2, 0x01), "channel id": (body, 0x02),
            "length": (at + 8, 0x40)}[field]  # the framing lost: read on at the next chunk
    data[flip[0]] ^= flip[1]
    damaged = tmp_path / "damaged"
    shutil.copytree(bag, damaged)
    (damaged / "rig.mcap").write_bytes(bytes(data[: len(data) * 2 // 3] if cut else data))
    result = repair(damaged)
    assert _topics(damaged) == _topics(bag)
    original, repaired = read_bag(bag), read_bag(damaged)
    if not cut:
        assert repaired.data == original.data and result.messages == len(original.data)
    for topic in repaired.topic_names:  # a prefix, message for message
        mine = [repaired.data[i] for i in repaired.indices(topic)]
        assert mine and mine == [original.data[i] for i in original.indices(topic)][: len(mine)]


def test_repair_refuses_definitions_that_nothing_can_check(tmp_path: Path) -> None:
    """rosbags' own writer computes no CRCs and defines its channels once, in the first
    chunk: cut before its summary, nothing tells whether that definition is intact."""
    plain = _plain_bag(tmp_path / "plain", version=8)
    m = read_mcap(plain / "plain.mcap")
    data = (plain / "plain.mcap").read_bytes()
    (plain / "plain.mcap").write_bytes(data[: m.chunks[2].start])
    with pytest.raises(InputFileError, match=r"not repaired: channel 1 \('/chatter'\) at byte "
                                             r"\d+ has no CRC over it and no copy"):
        repair(plain)
    assert not (plain / "plain.mcap.orig").exists()  # nothing was replaced
    text, complete = info(plain)
    assert not complete and "`bag repair` cannot repair it: plain.mcap: channel 1" in text


def test_repair_refuses_messages_outside_chunks_that_no_crc_covers(tmp_path: Path) -> None:
    from mcap.writer import Writer as McapWriter

    path = tmp_path / "unchunked.mcap"
    raw = TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data="x"),
                                  "std_msgs/msg/String")
    with path.open("wb") as f:  # messages outside chunks, no data-section CRC (its default)
        w = McapWriter(f, use_chunking=False)
        w.start("ros2", "test")
        schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = w.register_channel("/chatter", "cdr", schema)
        for k in range(40):
            w.add_message(channel, log_time=k, data=raw, publish_time=k)
        w.finish()
    path.write_bytes(path.read_bytes()[:-200])  # its summary cut off
    with pytest.raises(InputFileError, match="messages lie outside chunks, where no CRC"):
        repair(path)
