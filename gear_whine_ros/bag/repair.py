"""Repairing a bag whose writer was killed, or whose disk filled: `gear-whine bag repair`.

The recorder closes an MCAP chunk at least every second and hands it to the OS at
once, so a killed recorder leaves a file that is complete up to its last chunk but
has no summary, footer or `metadata.yaml`. Repair keeps the file's bytes up to the
end of the last complete, intact record exactly as they are (no message is
re-encoded), appends a summary (schemas, channels, chunk indexes, statistics,
summary offsets, footer, with CRCs) and writes `metadata.yaml`. The original file
is kept beside it as ``<name>.mcap.orig``; nothing is deleted.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import yaml

from gear_whine_ros.bag.bag_reader import METADATA, bag_files, read_bag
from gear_whine_ros.bag.mcap_reader import (
    MAGIC,
    ChunkInfo,
    McapFile,
    _Cursor,
    _decompress,
    read_mcap,
)
from gear_whine_ros.errors import InputFileError


@dataclass(frozen=True)
class RepairResult:
    path: Path
    repaired: list[str]  # file names rewritten
    messages: int  # messages in the repaired bag
    dropped_bytes: int  # bytes after the last complete record (a cut-off chunk)
    problems: list[str]  # why each rewritten file was incomplete

    def summary(self) -> str:
        if not self.repaired:
            return f"{self.path}: intact, nothing to repair ({self.messages} messages)"
        lines = [f"{self.path}: repaired {', '.join(self.repaired)}: {self.messages} messages "
                 f"kept, {self.dropped_bytes} bytes after the last intact record dropped "
                 "(originals kept as .orig)"]
        return "\n".join(lines + [f"  was: {p}" for p in self.problems])


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def _map(pairs: bytes) -> bytes:
    return struct.pack("<I", len(pairs)) + pairs


def _summary(m: McapFile, start: int) -> bytes:
    """Summary section + footer + magic for the file's kept bytes, which end at `start`."""
    groups: list[tuple[int, bytes]] = []
    schemas = b"".join(_record(0x03, struct.pack("<H", s.id) + _string(s.name)
                               + _string(s.encoding) + struct.pack("<I", len(s.data)) + s.data)
                       for s in m.schemas.values())
    channels = b"".join(_record(0x04, struct.pack("<HH", c.id, c.schema_id) + _string(c.topic)
                                + _string(c.message_encoding)
                                + _map(b"".join(_string(k) + _string(v)
                                                for k, v in c.metadata.items())))
                        for c in m.channels.values())
    chunk_indexes = b"".join(
        _record(0x08, struct.pack("<QQQQ", c.message_start, c.message_end, c.start, c.length)
                + _map(b"".join(struct.pack("<HQ", cid, off)
                                for cid, off in c.index_offsets.items()))
                + struct.pack("<Q", c.index_length) + _string(c.compression)
                + struct.pack("<QQ", c.compressed_size, c.uncompressed_size))
        for c in m.chunks)
    counts: dict[int, int] = dict.fromkeys(m.channels, 0)
    for cid in m.channel_ids:
        counts[cid] += 1
    times = m.log_times
    statistics = _record(0x0B, struct.pack(
        "<QHIIIIQQ", len(times), len(m.schemas), len(m.channels), 0, 0, len(m.chunks),
        min(times, default=0), max(times, default=0))
        + _map(b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(counts.items()))))
    groups = [(0x03, schemas), (0x04, channels), (0x08, chunk_indexes), (0x0B, statistics)]
    body = BytesIO()
    offsets = BytesIO()
    for op, data in groups:
        if data:
            offsets.write(_record(0x0E, struct.pack("<BQQ", op, start + body.tell(), len(data))))
            body.write(data)
    summary_offset_start = start + body.tell()
    body.write(offsets.getvalue())
    footer_fields = struct.pack("<QQ", start, summary_offset_start)
    head = body.getvalue() + struct.pack("<BQ", 0x02, 20) + footer_fields
    return head + struct.pack("<I", zlib.crc32(head)) + MAGIC


def _chunk_messages(buf: bytes, chunk: ChunkInfo) -> dict[int, list[tuple[int, int]]]:
    """(log time, offset in the uncompressed chunk) of every message, per channel."""
    c = _Cursor(buf, chunk.start + 9 + 16, chunk.start + chunk.length)
    size, _, compression = c.u64(), c.u32(), c.string()
    raw = _decompress(compression, c.take(c.u64()), size, chunk.start)
    out: dict[int, list[tuple[int, int]]] = {}
    pos = 0
    while pos < len(raw):
        op, length = struct.unpack_from("<BQ", raw, pos)
        if op == 0x05:
            cid, _, log_time = struct.unpack_from("<HIQ", raw, pos + 9)
            out.setdefault(cid, []).append((log_time, pos))
        pos += 9 + length
    return out


def _index_last_chunk(buf: bytes, m: McapFile) -> bytes:
    """Message index records for the last chunk if its own were cut off; moves good_end.

    The writer puts a chunk's message indexes right after it, so a kill can cut them;
    readers that go by the index (rosbags) would then miss that chunk's messages.
    """
    if not m.chunks:
        return b""
    chunk = m.chunks[-1]
    messages = _chunk_messages(buf, chunk)
    if set(messages) <= set(chunk.index_offsets):
        return b""
    m.good_end = chunk.start + chunk.length
    records = BytesIO()
    chunk.index_offsets.clear()
    for cid, entries in messages.items():
        chunk.index_offsets[cid] = m.good_end + records.tell()
        pairs = b"".join(struct.pack("<QQ", t, off) for t, off in entries)
        records.write(_record(0x07, struct.pack("<HI", cid, len(pairs)) + pairs))
    chunk.index_length = records.tell()
    return records.getvalue()


def _repair_file(path: Path, m: McapFile) -> None:
    buf = path.read_bytes()
    indexes = _index_last_chunk(buf, m)
    kept = buf[: m.good_end] + indexes
    data_end = _record(0x0F, struct.pack("<I", zlib.crc32(kept)))
    fixed = path.with_name(path.name + ".repairing")
    with fixed.open("xb") as f:
        f.write(kept + data_end + _summary(m, len(kept) + len(data_end)))
        f.flush()
        os.fsync(f.fileno())
    os.replace(path, path.with_name(path.name + ".orig"))
    os.replace(fixed, path)


def _qos_profiles(text: str) -> object:
    try:
        return yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []


def write_metadata(bag_dir: Path, files: list[Path]) -> None:
    """A rosbag2 (version 9) metadata.yaml for MCAP files that read strictly."""
    bag = read_bag(bag_dir, strict=False)  # the topics, merged over the files
    entries = []
    for f in files:
        m = read_mcap(f)
        times = m.log_times
        entries.append({"path": f.name,
                        "starting_time": {"nanoseconds_since_epoch": min(times, default=0)},
                        "duration": {"nanoseconds": max(times, default=0) - min(times, default=0)},
                        "message_count": len(times)})
    start = int(bag.time_ns.min()) if len(bag.time_ns) else 0
    end = int(bag.time_ns.max()) if len(bag.time_ns) else 0
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [f.name for f in files],
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": len(bag.time_ns),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                "serialization_format": t.message_encoding,
                                "offered_qos_profiles": _qos_profiles(t.offered_qos),
                                "type_description_hash": ""},
             "message_count": t.count}
            for t in bag.topics.values()],
        "compression_format": "",
        "compression_mode": "",
        "files": entries,
        "custom_data": {"gear_whine_ros.repaired": "true"},
        "ros_distro": "",
    }
    text = yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
    tmp = bag_dir / (METADATA + ".repairing")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, bag_dir / METADATA)


def repair(path: str | Path) -> RepairResult:
    """Repair the bag at `path` (a rosbag2 directory, or one .mcap file) in place.

    Raises
    ------
    InputFileError
        Not a bag, nothing recoverable (not even the first chunk), or not writable.
    """
    path = Path(path)
    files, info = bag_files(path, strict=False)
    scans = {f: read_mcap(f, strict=False) for f in files}
    broken = {f: m for f, m in scans.items() if not m.finished}
    for f, m in broken.items():
        if not m.channels:
            raise InputFileError(f"{f}: nothing to recover ({m.problem})")
    try:
        for f, m in broken.items():
            _repair_file(f, m)
        if path.is_dir() and (broken or info is None):
            write_metadata(path, files)
    except OSError as exc:
        raise InputFileError(f"cannot repair {path}: {exc.strerror or exc}") from None
    if not broken and info is not None:
        read_bag(path)  # intact and consistent, or a clear error for what is not repairable
    return RepairResult(path, [f.name for f in broken],
                        sum(len(m.data) for m in scans.values()),
                        sum(m.size - m.good_end for m in broken.values()),
                        [m.problem or "" for m in broken.values()])
