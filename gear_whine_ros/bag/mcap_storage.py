"""The bag's storage: a rosbag2 directory with one MCAP file (zstd chunks), written in
blocks of pre-built message records. `BagStorage` is all the rig's writer sees of it.

MCAP message records (31-byte header + CDR) for all topics of a tick are laid out side
by side in one row, so a slice of rows is already the byte stream of a chunk in time
order; only chunking and indexing touch Python per chunk, not per message. Everything
else (schemas, channels, summary, statistics, the `rosbag2` metadata record and
`metadata.yaml`, in the format of `rosbag2_metadata`) is rosbags' own `Writer`, whose
MCAP storage is extended here to take such blocks.
"""

from __future__ import annotations

import contextlib
import shutil
import struct
import zlib
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from io import BytesIO
from pathlib import Path
from typing import cast

import numpy as np
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import (
    McapWriter,
    PendingChunk,
    write_record,
    write_string,
    write_uint32,
    write_uint64,
)

from gear_whine_ros import __version__
from gear_whine_ros.bag import rosbag2_metadata
from gear_whine_ros.bag.cdr_template import TYPESTORE, CdrTemplate
from gear_whine_ros.bag.mcap_reader import MESSAGE_HEADER
from gear_whine_ros.contract.topics import TopicQos, TopicSpec
from gear_whine_ros.core.errors import InputFileError

CHUNK_BYTES = 2**20  # uncompressed MCAP chunk size, as rosbags uses
MIN_FREE_BYTES = 16 * 2**20  # a bag is not started on a disk with less free space


def record_template(cid: int, template: CdrTemplate) -> bytes:
    length = MESSAGE_HEADER.size - 9 + len(template.data)
    return MESSAGE_HEADER.pack(0x05, length, cid, 0, 0, 0) + template.data


def record_dtype(template: CdrTemplate, base: int, itemsize: int) -> np.dtype:
    """Dtype over a tick row: MCAP record header fields plus the CDR template's fields."""
    cdr = template.dtype(base + MESSAGE_HEADER.size, itemsize)
    fields = cast(Mapping[str, tuple[np.dtype, int]], cdr.fields)
    names = ["sequence", "log_time", "publish_time", *fields]
    formats = ["<u4", "<u8", "<u8", *(fields[n][0] for n in fields)]
    offsets = [base + 11, base + 15, base + 23, *(fields[n][1] for n in fields)]
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


class _BulkMcapStorage(McapWriter):
    """rosbags' MCAP storage plus appending many pre-built message records at once.

    Schemas and channels go into the data section before any chunk (rosbags puts them
    in the first chunk), handed to the OS at once: a file whose first chunk is cut off
    or damaged still says what its later chunks hold. Every chunk also opens with a
    copy of all of them (and a chunk under way gets those added meanwhile): the
    records outside chunks have no CRC of their own until the data-section CRC is
    written at the end, so after a killed writer the chunks' CRC-checked copies are
    what tells `bag repair` whether those records are intact.
    """

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.definitions = BytesIO()  # every schema and channel record so far

    def _define(self, add: Callable[[], None]) -> None:
        """Run rosbags' `add_msgtype`/`add_connection` (which write to chunk.bio) and put
        the record outside chunks, in the definitions and in a chunk under way."""
        chunk_bio, self.chunk.bio = self.chunk.bio, BytesIO()
        try:
            add()
            record = self.chunk.bio.getvalue()
        finally:
            self.chunk.bio = chunk_bio
        self.bio.write(record)
        self.definitions.write(record)
        if chunk_bio.tell():  # its later messages may be on this channel
            chunk_bio.write(record)
        self.bio.flush()

    def add_msgtype(self, connection: Connection) -> None:
        self._define(lambda: McapWriter.add_msgtype(self, connection))

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        self._define(lambda: McapWriter.add_connection(self, connection, offered_qos_profiles))

    def _open_chunk(self) -> None:
        if not self.chunk.bio.tell():
            self.chunk.bio.write(self.definitions.getbuffer())

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        self._open_chunk()
        super().write(connection, timestamp, data)

    @property
    def pending_bytes(self) -> int:
        return self.chunk.bio.tell()

    def write_block(self, data: bytes, index: Sequence[tuple[int, np.ndarray, np.ndarray]]) -> None:
        """Append message records; `index` holds (channel id, log times, offsets in data)."""
        if not data:
            return
        self._open_chunk()
        start = self.chunk.bio.tell()
        self.chunk.bio.write(data)
        for cid, times, offsets in index:
            if not len(times):
                continue
            entries = np.empty((len(times), 2), dtype="<u8")
            entries[:, 0] = times
            entries[:, 1] = offsets + start
            self.chunk.msgs[cid].append(entries)
            self.channel_stats[cid] += len(times)
            t_min, t_max = int(times.min()), int(times.max())
            self.chunk.message_start_time = min(self.chunk.message_start_time, t_min)
            self.chunk.message_end_time = max(self.chunk.message_end_time, t_max)
            self.message_start_time = min(self.message_start_time, t_min)
            self.message_end_time = max(self.message_end_time, t_max)
        if self.chunk.bio.tell() > CHUNK_BYTES:
            self.close_chunk()

    def close_chunk(self) -> None:
        """rosbags' `close_chunk` with the message indexes written by numpy, not per message."""
        chunk = self.chunk
        if not chunk.msgs:  # MCAP spec: times are 0 in a chunk without messages
            chunk.message_start_time = chunk.message_end_time = 0
        rec = BytesIO()
        write_uint64(rec, chunk.message_start_time)
        write_uint64(rec, chunk.message_end_time)
        write_uint64(rec, chunk.bio.tell())
        write_uint32(rec, zlib.crc32(chunk.bio.getbuffer()))  # readers find damaged chunks
        compressed = self.compressor(chunk.bio.getvalue())
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        rec.write(compressed)
        chunk_start = self.bio.tell()
        write_record(self.bio, 0x06, rec)
        chunk_end = self.bio.tell()

        offsets: list[tuple[int, int]] = []
        for cid, msgs in chunk.msgs.items():
            # Entries are (k, 2) arrays from write_block or (ts, offset) tuples from write.
            entries = np.concatenate([np.asarray(m, dtype="<u8").reshape(-1, 2) for m in msgs])
            offsets.append((cid, self.bio.tell()))
            self.bio.write(struct.pack("<BQHI", 0x07, 6 + entries.nbytes, cid, entries.nbytes))
            self.bio.write(entries.tobytes())

        rec = BytesIO()
        write_uint64(rec, chunk.message_start_time)
        write_uint64(rec, chunk.message_end_time)
        write_uint64(rec, chunk_start)
        write_uint64(rec, chunk_end - chunk_start)
        write_uint32(rec, len(offsets) * 10)
        for cid, offset in offsets:
            rec.write(struct.pack("<HQ", cid, offset))
        write_uint64(rec, self.bio.tell() - chunk_end)
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        write_uint64(rec, chunk.bio.tell())
        self.chunks.append(rec)
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        # To the OS at once: a killed writer leaves every closed chunk readable on disk.
        self.bio.flush()

    def close(self, version: int, metadata: str) -> None:
        """rosbags' `close`, with the MCAP statistics' start time 0 when there are no messages."""
        if not any(self.channel_stats.values()):
            self.message_start_time = 0  # rosbags leaves 2**63 - 1; the MCAP spec says 0
        super().close(version, metadata)
        _seal(self.path)


def _seal(path: Path) -> None:
    """Write the data-section and summary CRCs into a closed MCAP file (rosbags writes 0).

    With both CRCs (and the chunks'), a reader detects any damaged byte of the file.
    rosbags puts the data-end record right before the summary the footer points at.
    The file is read back in blocks: a long recording need not fit in memory twice.
    """
    with path.open("r+b") as f:
        size = f.seek(0, 2)
        footer = size - 8 - 29  # footer record (9 + 20 bytes), then the magic
        f.seek(footer)
        op, length, summary_start = struct.unpack("<BQQ", f.read(17))
        data_end = summary_start - 13
        f.seek(data_end)
        if (op, length) != (0x02, 20) or f.read(9) != b"\x0f" + _U64_4:
            raise RuntimeError(f"{path}: unexpected MCAP layout from rosbags, cannot seal")
        data_crc = _crc_of(f, 0, data_end)
        f.seek(data_end + 9)
        f.write(struct.pack("<I", data_crc))
        summary_crc = _crc_of(f, summary_start, footer + 9 + 16)  # after the data CRC is in
        f.seek(footer + 9 + 16)
        f.write(struct.pack("<I", summary_crc))


def _crc_of(f, start: int, end: int, block: int = 2**22) -> int:
    """CRC-32 of bytes start..end of an open file."""
    f.seek(start)
    crc = 0
    while start < end:
        data = f.read(min(block, end - start))
        crc = zlib.crc32(data, crc)
        start += len(data)
    return crc


_U64_4 = struct.pack("<Q", 4)


class _BulkWriter(Writer):
    """rosbags `Writer` whose MCAP storage also accepts blocks of message records."""

    STORAGE_PLUGINS = {StoragePlugin.MCAP: _BulkMcapStorage}  # noqa: RUF012 (rosbags' hook)

    def write_block(self, data: bytes, index: Sequence[tuple[int, np.ndarray, np.ndarray]]) -> None:
        cast(_BulkMcapStorage, self.storage).write_block(data, index)
        for cid, times, _ in index:
            if len(times):
                self.counts[cid] += len(times)
                self.min_timestamp = min(self.min_timestamp, int(times.min()))
                self.max_timestamp = max(self.max_timestamp, int(times.max()))


class BagStorage:
    """A new rosbag2 directory (MCAP, zstd chunks) written in blocks of message records:
    topics in, record blocks in, chunks closed on demand; never overwrites."""

    def __init__(self, path: Path) -> None:
        if path.exists():
            raise InputFileError(f"bag path exists already, not overwriting: {path}")
        if not path.parent.is_dir():
            raise InputFileError(f"parent directory of bag path does not exist: {path}")
        free = shutil.disk_usage(path.parent).free
        if free < MIN_FREE_BYTES:
            raise InputFileError(f"cannot create bag {path}: only {free // 2**20} MiB free "
                                 f"there, {MIN_FREE_BYTES // 2**20} MiB needed to start")
        self._writer = _BulkWriter(path, version=rosbag2_metadata.VERSION,
                                   storage_plugin=StoragePlugin.MCAP)
        # STORAGE = compression inside the MCAP chunks (what Foxglove and ros2 bag read);
        # FILE would compress the whole file into .mcap.zstd instead.
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.set_custom_data("gear_whine_ros.version", __version__)
        try:
            self._writer.open()
        except Exception as exc:
            raise InputFileError(f"cannot create bag {path}: {exc}") from None

    @property
    def _mcap(self) -> _BulkMcapStorage:
        return cast(_BulkMcapStorage, self._writer.storage)

    def add_topic(self, spec: TopicSpec) -> int:
        """A channel for the topic (its type and offered QoS); its id."""
        return self._writer.add_connection(spec.name, spec.msgtype, typestore=TYPESTORE,
                                           offered_qos_profiles=[rosbags_qos(spec.qos)]).id

    def set_custom_data(self, key: str, value: str) -> None:
        """A custom_data entry of the metadata (written when the bag is closed)."""
        self._writer.set_custom_data(key, value)

    def write_block(self, data: bytes, index: Sequence[tuple[int, np.ndarray, np.ndarray]]
                    ) -> None:
        """Message records; `index`: (channel id, log times, offsets in data) per channel."""
        self._writer.write_block(data, index)

    @property
    def pending_bytes(self) -> int:
        """Bytes in the chunk under way (not on disk yet)."""
        return self._mcap.pending_bytes

    def count(self, channel: int) -> int:
        """Messages written so far on a channel."""
        return self._writer.counts[channel]

    def close_chunk(self) -> None:
        """The chunk under way to disk now, if it holds anything."""
        if self._mcap.pending_bytes:
            self._mcap.close_chunk()

    def abort(self) -> None:
        """Close the file as it is, without a summary (after a write error)."""
        with contextlib.suppress(OSError):  # the file is as complete as the disk let it be
            self._mcap.bio.close()

    def close(self) -> None:
        """Finalise: the last chunk, the index, the summary, metadata.yaml."""
        self._writer.close()


def rosbags_qos(qos: TopicQos) -> Qos:
    """Convert a `TopicQos` to the rosbags `Qos` recorded as offered_qos_profiles."""
    # Deadline, lifespan and lease 0 s = RMW_DURATION_UNSPECIFIED: "the default",
    # which is what an rclpy publisher offers unless told otherwise.
    unspecified = QosTime(0, 0)
    return Qos(
        history=QosHistory[qos.history.upper()],
        depth=qos.depth,
        reliability=QosReliability[qos.reliability.upper()],
        durability=QosDurability[qos.durability.upper()],
        deadline=unspecified,
        lifespan=unspecified,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=unspecified,
        avoid_ros_namespace_conventions=False,
    )
