"""Reading one MCAP file, record by record, checking everything the format lets us check.

Why not a library reader: the rig's users read bags that a killed recorder left
unfinished, and bags damaged on a disk; both must end in one clear sentence (which
byte, what is wrong, what to do), never in a traceback or a hang, and a repair must
know exactly where the good data ends. This reader walks the file from the start
(the summary is not needed, so an unfinished file reads up to its last complete
record) and checks, against the MCAP specification (mcap.dev/spec):

* the magic at both ends, record lengths within the file and within each record;
* chunk sizes, the chunk CRC and the data-section CRC (when the writer computed them:
  0 means "not computed"), decompression to exactly the stated size;
* channels and schemas referenced before use, one definition per id;
* the footer's summary offset and CRC, the statistics' counts against the messages.

`strict=True` raises `InputFileError` at the first problem; `strict=False` (salvage)
stops there and says why in `McapFile.problem`, keeping what came before.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from gear_whine_ros.errors import InputFileError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_STATISTICS, OP_DATA_END = 0x07, 0x0B, 0x0F
SUMMARY_OPS = {0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E}  # records allowed after DataEnd
CHUNK_LIMIT = 2**30  # [bytes] largest uncompressed chunk accepted (rosbag2 writes ~1 MiB)

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log and publish time
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


class McapError(Exception):
    """A problem at a byte offset of the file (turned into InputFileError or a salvage stop)."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(f"{reason} (at byte {offset})")
        self.offset = offset


@dataclass(frozen=True)
class Schema:
    id: int
    name: str  # the message type, e.g. sensor_msgs/msg/Imu
    encoding: str  # ros2msg, ros2idl, ...
    data: bytes  # the message definition


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str  # cdr for ROS 2
    metadata: dict[str, str]


@dataclass
class ChunkInfo:
    """Where a complete chunk sits in the file (what a chunk index record holds)."""

    start: int  # offset of the chunk record
    length: int  # bytes of the chunk record
    message_start: int  # [ns] earliest log time in it (0 if it holds no messages)
    message_end: int  # [ns]
    compression: str
    compressed_size: int
    uncompressed_size: int
    index_offsets: dict[int, int] = field(default_factory=dict)  # channel -> message index
    index_length: int = 0  # bytes of the message index records after the chunk


@dataclass
class McapFile:
    """What one MCAP file holds: its messages in file order, and how the reading ended."""

    path: Path
    profile: str = ""
    library: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    channel_ids: list[int] = field(default_factory=list)  # per message
    log_times: list[int] = field(default_factory=list)  # per message [ns]
    data: list[bytes] = field(default_factory=list)  # per message, serialized
    chunks: list[ChunkInfo] = field(default_factory=list)
    finished: bool = False  # footer and closing magic read: the writer closed the file
    problem: str | None = None  # salvage: why the reading stopped early
    good_end: int = 0  # bytes of the file up to the end of the last complete record
    size: int = 0

    def msgtype(self, channel_id: int) -> str:
        channel = self.channels[channel_id]
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema else ""


class _Cursor:
    """Bounded reads of one record's body: running past its end is a McapError."""

    def __init__(self, buf: bytes, start: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, start, end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise McapError(self.pos, "a field runs past the end of its record")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def string(self) -> str:
        raw = self.take(self.u32())
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise McapError(self.pos, "a string is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        size = self.u32()
        if self.pos + size > self.end:
            raise McapError(self.pos, "a map runs past the end of its record")
        inner = _Cursor(self.buf, self.pos, self.pos + size)
        out: dict[str, str] = {}
        while inner.pos < inner.end:
            key = inner.string()
            out[key] = inner.string()
        self.pos = inner.end
        return out


def _decompress(compression: str, data: bytes, size: int, offset: int) -> bytes:
    if size > CHUNK_LIMIT:
        raise McapError(offset, f"chunk claims {size} bytes uncompressed, over the "
                                f"{CHUNK_LIMIT} accepted")
    try:
        if compression == "":
            out = data
        elif compression == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            import lz4.frame

            out = lz4.frame.decompress(data)
        else:
            raise McapError(offset, f"chunk compression {compression!r} is not supported")
    except McapError:
        raise
    except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError: damaged data
        raise McapError(offset, f"chunk does not decompress ({exc})") from None
    if len(out) != size:
        raise McapError(offset, f"chunk decompresses to {len(out)} bytes, not the {size} stated")
    return out


class _Parser:
    def __init__(self, path: Path, buf: bytes) -> None:
        self.buf = buf
        self.out = McapFile(path, size=len(buf))
        self.counts: dict[int, int] = {}
        self.stats: tuple[int, dict[int, int]] | None = None
        self.summary_start = 0

    # ------------------------------------------------------------------ definitions
    def schema(self, c: _Cursor, offset: int) -> None:
        sid, name, encoding = c.u16(), c.string(), c.string()
        schema = Schema(sid, name, encoding, c.take(c.u32()))
        if sid == 0:
            raise McapError(offset, "schema id 0 is reserved")
        known = self.out.schemas.setdefault(sid, schema)
        if known != schema:
            raise McapError(offset, f"schema {sid} is defined twice, differently")

    def channel(self, c: _Cursor, offset: int) -> None:
        cid, sid, topic, encoding = c.u16(), c.u16(), c.string(), c.string()
        channel = Channel(cid, sid, topic, encoding, c.string_map())
        if sid and sid not in self.out.schemas:
            raise McapError(offset, f"channel {cid} ({topic}) uses schema {sid}, not defined")
        known = self.out.channels.setdefault(cid, channel)
        if known != channel:
            raise McapError(offset, f"channel {cid} is defined twice, differently")
        self.counts.setdefault(cid, 0)

    # ------------------------------------------------------------------ data
    def records(self, buf: bytes, pos: int, end: int, in_chunk: bool) -> int:
        """Parse records in buf[pos:end]; returns where the data section ends (or end)."""
        out = self.out
        cids, times, datas = out.channel_ids, out.log_times, out.data
        channels, counts = out.channels, self.counts
        unpack_message, unpack_record = _MESSAGE.unpack_from, _RECORD.unpack_from
        while pos < end:
            if pos + 9 > end:
                raise McapError(pos, "a record is cut off in its header")
            op, length = unpack_record(buf, pos)
            body, nxt = pos + 9, pos + 9 + length
            if nxt > end:
                where = "its chunk" if in_chunk else "the file"
                raise McapError(pos, f"a record (opcode 0x{op:02x}) runs past the end of {where}")
            if op == OP_MESSAGE:
                if length < 22:
                    raise McapError(pos, "a message record is too short")
                _, _, cid, _, log_time, _ = unpack_message(buf, pos)
                if cid not in channels:
                    raise McapError(pos, f"a message on channel {cid}, never defined")
                cids.append(cid)
                times.append(log_time)
                datas.append(buf[body + 22 : nxt])
                counts[cid] += 1
            elif op == OP_SCHEMA:
                self.schema(_Cursor(buf, body, nxt), pos)
            elif op == OP_CHANNEL:
                self.channel(_Cursor(buf, body, nxt), pos)
            elif in_chunk:
                raise McapError(pos, f"record opcode 0x{op:02x} is not allowed inside a chunk")
            elif op == OP_CHUNK:
                self.chunk(_Cursor(buf, body, nxt), pos)
            elif op == OP_MESSAGE_INDEX and out.chunks and length >= 2:
                chunk = out.chunks[-1]  # the indexes follow their chunk
                if chunk.start + chunk.length + chunk.index_length == pos:
                    chunk.index_offsets[_U16.unpack_from(buf, body)[0]] = pos
                    chunk.index_length += 9 + length
            elif op == OP_DATA_END:
                return pos
            elif op in (OP_HEADER, OP_FOOTER):
                raise McapError(pos, f"record opcode 0x{op:02x} in the data section")
            elif op == 0 or (op >= 0x80 and op != 0xFF):
                pass  # reserved / private records: the spec says skip them
            # message indexes, attachments, metadata: skipped (nothing here needs them)
            if not in_chunk:
                out.good_end = nxt
            pos = nxt
        return end

    def chunk(self, c: _Cursor, offset: int) -> None:
        c.u64(), c.u64()  # message start and end time: derived, not trusted
        size, crc, compression = c.u64(), c.u32(), c.string()
        data = c.take(c.u64())
        if c.pos != c.end:
            raise McapError(offset, "chunk record is longer than its data")
        raw = _decompress(compression, data, size, offset)
        if crc and zlib.crc32(raw) != crc:
            raise McapError(offset, "chunk CRC does not match its data")
        before = len(self.out.data)
        try:
            self.records(raw, 0, len(raw), in_chunk=True)
        except McapError as exc:  # offsets inside a chunk mean nothing on disk
            del self.out.channel_ids[before:], self.out.log_times[before:], self.out.data[before:]
            raise McapError(offset, f"inside a chunk: {exc}") from None
        times = self.out.log_times[before:]
        self.out.chunks.append(ChunkInfo(offset, c.end - offset, min(times, default=0),
                                         max(times, default=0), compression, len(data), size))

    # ------------------------------------------------------------------ summary
    def summary(self, pos: int) -> None:
        buf = self.buf
        self.summary_start = pos
        while True:
            if pos + 9 > len(buf):
                raise McapError(pos, "the file ends inside its summary (no footer)")
            op, length = _RECORD.unpack_from(buf, pos)
            nxt = pos + 9 + length
            if nxt > len(buf):
                raise McapError(pos, f"a summary record (opcode 0x{op:02x}) runs past the file")
            c = _Cursor(buf, pos + 9, nxt)
            if op == OP_FOOTER:
                self.footer(c, pos)
                return
            if op not in SUMMARY_OPS and not op >= 0x80:
                raise McapError(pos, f"record opcode 0x{op:02x} is not allowed in the summary")
            if op == OP_SCHEMA:
                self.schema(c, pos)
            elif op == OP_CHANNEL:
                self.channel(c, pos)
            elif op == OP_STATISTICS:
                total = c.u64()
                c.u16(), c.u32(), c.u32(), c.u32(), c.u32(), c.u64(), c.u64()
                per = _Cursor(buf, c.pos + 4, c.pos + 4 + c.u32())
                if per.end > c.end:
                    raise McapError(pos, "the statistics' channel counts run past the record")
                counts = {}
                while per.pos < per.end:
                    cid = per.u16()
                    counts[cid] = per.u64()
                self.stats = (total, counts)
            pos = nxt

    def footer(self, c: _Cursor, pos: int) -> None:
        summary_start, summary_offset_start, crc = c.u64(), c.u64(), c.u32()
        expected = self.summary_start if self.summary_start != pos else 0  # 0: no summary
        if summary_start != expected:
            raise McapError(pos, "the footer's summary offset does not point at the summary")
        if summary_offset_start and not self.summary_start <= summary_offset_start < pos:
            raise McapError(pos, "the footer's summary-offset offset is outside the summary")
        if crc and summary_start and zlib.crc32(self.buf[summary_start : pos + 9 + 16]) != crc:
            raise McapError(pos, "summary CRC does not match")
        end = c.end
        if self.buf[end : end + 8] != MAGIC or end + 8 != len(self.buf):
            raise McapError(end, "the file does not end with the MCAP magic after its footer")

    def check_statistics(self) -> None:
        if self.stats is None:
            return
        total, per_channel = self.stats
        seen = sum(self.counts.values())
        if total != seen:
            raise McapError(self.summary_start, f"the statistics count {total} messages, "
                                                f"the file holds {seen}")
        for cid, n in per_channel.items():
            if self.counts.get(cid, 0) != n:
                raise McapError(self.summary_start, f"the statistics count {n} messages on "
                                                    f"channel {cid}, the file holds "
                                                    f"{self.counts.get(cid, 0)}")

    # ------------------------------------------------------------------ file
    def parse(self) -> None:
        buf, out = self.buf, self.out
        if buf[:8] != MAGIC:
            raise McapError(0, "not an MCAP file (no MCAP magic at the start)")
        if len(buf) < 17 or buf[8] != OP_HEADER:
            raise McapError(8, "no header record after the magic")
        _, length = _RECORD.unpack_from(buf, 8)
        c = _Cursor(buf, 17, min(17 + length, len(buf)))
        if 17 + length > len(buf):
            raise McapError(8, "the header record runs past the end of the file")
        out.profile, out.library = c.string(), c.string()
        out.good_end = 17 + length
        data_end = self.records(buf, out.good_end, len(buf), in_chunk=False)
        if data_end == len(buf):
            raise McapError(len(buf), "the file ends without a data-end record and summary "
                                      "(not closed by its writer)")
        c = _Cursor(buf, data_end + 9, data_end + 9 + _RECORD.unpack_from(buf, data_end)[1])
        crc = c.u32()
        if crc and zlib.crc32(buf[:data_end]) != crc:
            raise McapError(data_end, "data section CRC does not match")
        self.summary(c.end)
        self.check_statistics()
        out.finished = True


def read_mcap(path: str | Path, strict: bool = True) -> McapFile:
    """All messages of an MCAP file; see the module docstring for `strict`.

    Raises
    ------
    InputFileError
        The file cannot be read, or (strict) is not a complete, intact MCAP file.
    """
    path = Path(path)
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read {path}: {exc.strerror or exc}") from None
    parser = _Parser(path, buf)
    try:
        parser.parse()
    except McapError as exc:
        if strict:
            kept = len(parser.out.data)
            hint = f"; `gear-whine bag repair` recovers the {kept} messages before it"
            raise InputFileError(f"cannot read bag file {path}: {exc}{hint if kept else ''}") \
                from None
        parser.out.problem = str(exc)
    return parser.out
