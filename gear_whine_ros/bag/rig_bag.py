"""Fast writing and reading of rig bags: rosbag2 directories with one MCAP file.

Writing builds, per topic, a CDR byte template once and fills a whole batch of
messages with numpy; MCAP message records (31-byte header + CDR) for all topics of
a tick are laid out side by side in one row, so a slice of rows is already the byte
stream of a chunk in time order. Only chunking and indexing touch Python per chunk,
not per message. Everything else (schemas, channels, summary, statistics, the
`rosbag2` metadata record and `metadata.yaml`, in the format of `rosbag2_metadata`)
is rosbags' own `Writer`.

Reading takes the raw CDR bytes from `bag_reader` (which checks the file); when all messages
of a topic share the first message's layout they are decoded at once with
`numpy.frombuffer`, otherwise message by message with `deserialize_cdr`.
"""

from __future__ import annotations

import contextlib
import copy
import shutil
import struct
import zlib
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from types import TracebackType
from typing import Any, cast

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
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from gear_whine_ros import __version__
from gear_whine_ros.bag import rosbag2_metadata
from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.mcap_reader import MESSAGE_HEADER
from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    ENCODER,
    FXLMS_WEIGHTS,
    GEAR_ANGULAR_ACCEL,
    GEAR_BEARING_IMU,
    JOINT_NAMES,
    MESH,
    MESH_FIELDS,
    PINION_ANGULAR_ACCEL,
    PINION_BEARING_IMU,
    STEADY_TORQUE,
    TICK_TOPICS,
    TORQUE_RIPPLE,
    TopicQos,
    TopicSpec,
    layout_label,
    parse_layout_label,
)
from gear_whine_ros.core.errors import InputFileError

# The five message types used here are identical (definition and RIHS01 hash) in
# Humble, Jazzy and Kilted, so either store describes bags of all three.
TYPESTORE: Typestore = get_typestore(Stores.ROS2_HUMBLE)

# Readable fields per message type: the value regions of the fast layouts.
VALUE_PATHS: dict[str, tuple[str, ...]] = {
    "sensor_msgs/msg/JointState": ("position", "velocity", "effort"),
    "sensor_msgs/msg/Imu": tuple(
        f"{v}.{a}" for v in ("angular_velocity", "linear_acceleration") for a in "xyz"
    ),
    "geometry_msgs/msg/AccelStamped": tuple(
        f"accel.{v}.{a}" for v in ("linear", "angular") for a in "xyz"
    ),
    "geometry_msgs/msg/WrenchStamped": tuple(
        f"wrench.{v}.{a}" for v in ("force", "torque") for a in "xyz"
    ),
    "std_msgs/msg/Float64MultiArray": ("data",),
}

_NS_PER_S = 1_000_000_000
_MAX_TIME_NS = (2**31 - 1) * _NS_PER_S  # header.stamp.sec is int32
CHUNK_BYTES = 2**20  # uncompressed MCAP chunk size, as rosbags uses
MIN_FREE_BYTES = 16 * 2**20  # a bag is not started on a disk with less free space


# --------------------------------------------------------------------------- CDR templates


def _get(obj: object, path: str) -> Any:
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


def _set(obj: object, path: str, value: object) -> None:
    *parents, last = path.split(".")
    setattr(_get(obj, ".".join(parents)) if parents else obj, last, value)


@dataclass(frozen=True)
class CdrTemplate:
    """One serialized message plus the byte offsets of the values that change.

    Attributes
    ----------
    msgtype : str
        ROS 2 message type.
    data : bytes
        CDR bytes (with the 4-byte encapsulation header) of the template message.
    stamp_offset : int | None
        Offset of ``header.stamp`` (int32 sec, uint32 nanosec); None without header.
    fields : dict[str, tuple[int, tuple[int, ...]]]
        Message field path -> (offset, shape) of its little-endian float64 values;
        shape () for a scalar, (n,) for an array or sequence of length n.
    """

    msgtype: str
    data: bytes
    stamp_offset: int | None
    fields: dict[str, tuple[int, tuple[int, ...]]]

    def dtype(self, base: int = 0, itemsize: int | None = None) -> np.dtype:
        """Structured dtype of the stamp and the value fields, shifted by `base` bytes."""
        names: list[str] = []
        formats: list[Any] = []
        offsets: list[int] = []
        if self.stamp_offset is not None:
            names += ["stamp_sec", "stamp_nanosec"]
            formats += ["<i4", "<u4"]
            offsets += [base + self.stamp_offset, base + self.stamp_offset + 4]
        for path, (offset, shape) in self.fields.items():
            if shape != (0,):  # an empty sequence has no bytes to view
                names.append(path)
                formats.append(("<f8", shape) if shape else "<f8")
                offsets.append(base + offset)
        size = len(self.data) + base if itemsize is None else itemsize
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})

    def value_mask(self) -> np.ndarray:
        """Boolean mask over `data`: True where stamp or value bytes are."""
        mask = np.zeros(len(self.data), dtype=bool)
        if self.stamp_offset is not None:
            mask[self.stamp_offset : self.stamp_offset + 8] = True
        for offset, shape in self.fields.values():
            mask[offset : offset + 8 * int(np.prod(shape, dtype=int))] = True
        return mask

    def fill(self, time_ns: np.ndarray, values: Mapping[str, np.ndarray]) -> np.ndarray:
        """Return an (N, len(data)) uint8 array: one serialized message per row."""
        rows = np.empty((len(time_ns), len(self.data)), dtype=np.uint8)
        rows[:] = np.frombuffer(self.data, dtype=np.uint8)
        _fill_fields(rows.view(self.dtype())[:, 0], self.stamp_offset, time_ns, values)
        return rows


def _fill_fields(
    rec: np.ndarray, stamped: int | None, time_ns: np.ndarray, values: Mapping[str, np.ndarray]
) -> None:
    if stamped is not None:
        rec["stamp_sec"] = time_ns // _NS_PER_S
        rec["stamp_nanosec"] = time_ns % _NS_PER_S
    for path, value in values.items():
        rec[path] = value


def make_template(
    message: object, paths: Sequence[str], typestore: Typestore = TYPESTORE
) -> CdrTemplate:
    """Serialize `message` and locate its header stamp and the float64 fields at `paths`.

    The fields are found by serializing a copy whose stamp and fields hold sentinel
    values and searching for their bytes, so the offsets come from rosbags' own
    serializer (alignment included) rather than from a re-implementation of CDR.
    """
    msgtype: str = message.__msgtype__  # type: ignore[attr-defined]
    data = bytes(typestore.serialize_cdr(message, msgtype))
    probe = copy.deepcopy(message)
    rng = np.random.default_rng(0x6EA2)  # fixed: the same message gives the same template
    shapes: dict[str, tuple[int, ...]] = {}
    patterns: dict[str, bytes] = {}
    for path in paths:
        current = _get(message, path)
        shapes[path] = current.shape if isinstance(current, np.ndarray) else ()
        sentinel = rng.uniform(1.0, 2.0, shapes[path]) * 1e-300  # bytes no real value has
        _set(probe, path, sentinel if shapes[path] else float(sentinel))
        patterns[path] = sentinel.astype("<f8").tobytes()
    stamped = hasattr(message, "header")
    if stamped:
        _set(probe, "header.stamp.sec", 0x3C5A7E11)
        _set(probe, "header.stamp.nanosec", 0x3B1F2A97)
    probed = bytes(typestore.serialize_cdr(probe, msgtype))
    if len(probed) != len(data):
        raise ValueError(f"{msgtype}: layout depends on the values at {list(paths)}")

    def locate(pattern: bytes, what: str) -> int:
        if not pattern:
            return 0  # an empty sequence: nothing to locate
        offset = probed.find(pattern)
        if offset < 0 or probed.find(pattern, offset + 1) >= 0:
            raise ValueError(f"{msgtype}: cannot locate {what} in the serialized message")
        return offset

    stamp = locate(struct.pack("<iI", 0x3C5A7E11, 0x3B1F2A97), "stamp") if stamped else None
    fields = {path: (locate(patterns[path], path), shapes[path]) for path in paths}
    template = CdrTemplate(msgtype, data, stamp, fields)
    same = np.frombuffer(data, np.uint8) == np.frombuffer(probed, np.uint8)
    if not np.all(same | template.value_mask()):
        raise ValueError(f"{msgtype}: fields at {list(paths)} do not cover every changed byte")
    return template


def _message(spec: TopicSpec, fields: Sequence[str] = ()) -> object:
    """Return the constant part of the message of `spec` (values 0, stamp 0)."""
    t = TYPESTORE.types
    cls = t[spec.msgtype]
    header = t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](0, 0), spec.frame_id)

    def vector3() -> object:
        return t["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0)

    if spec.msgtype == "sensor_msgs/msg/JointState":
        zeros = np.zeros(len(JOINT_NAMES))
        return cls(header, list(JOINT_NAMES), zeros, zeros.copy(), np.zeros(0))
    if spec.msgtype == "sensor_msgs/msg/Imu":
        not_provided = np.zeros(9)
        not_provided[0] = -1.0  # REP 145: element 0 = -1 means "no such estimate"
        # Identity rather than an all-zero quaternion: viewers normalise orientations.
        orientation = t["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)
        unknown = np.zeros(9)  # REP 145: an all-zero covariance means "unknown"
        args = (orientation, not_provided, vector3(), not_provided.copy(), vector3(), unknown)
        return cls(header, *args)
    if spec.msgtype == "geometry_msgs/msg/AccelStamped":
        return cls(header, t["geometry_msgs/msg/Accel"](vector3(), vector3()))
    if spec.msgtype == "geometry_msgs/msg/WrenchStamped":
        return cls(header, t["geometry_msgs/msg/Wrench"](vector3(), vector3()))
    if spec.msgtype == "std_msgs/msg/Float64MultiArray":
        dim = t["std_msgs/msg/MultiArrayDimension"](layout_label(fields), len(fields), len(fields))
        return cls(t["std_msgs/msg/MultiArrayLayout"]([dim], 0), np.zeros(len(fields)))
    raise ValueError(f"no template for {spec.msgtype}")  # pragma: no cover


def topic_template(spec: TopicSpec, fields: Sequence[str] = ()) -> CdrTemplate:
    """Return the CDR template of a rig topic (`fields` labels a Float64MultiArray)."""
    return make_template(_message(spec, fields), VALUE_PATHS[spec.msgtype])


# --------------------------------------------------------------------------- tick batches


def _float_array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"TickBatch.{name}: need real numbers, got dtype {arr.dtype}")
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    ):
        raise ValueError(f"TickBatch.{name}: need shape {want}, got {arr.shape}")
    return arr.astype(np.float64, copy=False)


def _time_array(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iu":
        raise ValueError(f"TickBatch.{name}: need integer nanoseconds, got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ValueError(f"TickBatch.{name}: need shape (N,), got {arr.shape}")
    if arr.size and (arr.min() < 0 or arr.max() > _MAX_TIME_NS):
        raise ValueError(f"TickBatch.{name}: times must lie in [0, {_MAX_TIME_NS}] ns")
    arr = arr.astype(np.int64, copy=False)
    if np.any(np.diff(arr) < 0):
        raise ValueError(f"TickBatch.{name}: times must not decrease")
    return arr


@dataclass
class TickBatch:
    """N consecutive sensor ticks of the rig (SI units), plus optional FxLMS weights.

    Attributes
    ----------
    time_ns : (N,) int64
        Simulation time [ns]; written as header.stamp and as MCAP log and publish time.
    position, velocity : (N, 4) float64
        Shaft angles [rad] and speeds [rad/s] in `JOINT_NAMES` order.
    gear_bearing_accel, pinion_bearing_accel : (N, 2) float64
        Bearing-block accelerations [m/s^2]: column 0 = PLOA (x), column 1 = LOA (y).
    gear_angular_accel, pinion_angular_accel : (N,) float64
        Angular accelerations [rad/s^2].
    steady_torque, torque_ripple, drive_torque : (N,) float64
        T_s, y and the applied M_d [N m].
    mesh : (N, F) float64
        Mesh ground truth, columns in the writer's `mesh_fields` order.
    weights : (M, K) float64 or None
        FxLMS weights, columns in the writer's `weight_fields` order.
    weights_time_ns : (M,) int64 or None
        Times of the weight rows [ns], within [time_ns[0], time_ns[-1]].
    """

    time_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    gear_bearing_accel: np.ndarray
    pinion_bearing_accel: np.ndarray
    gear_angular_accel: np.ndarray
    pinion_angular_accel: np.ndarray
    steady_torque: np.ndarray
    torque_ripple: np.ndarray
    drive_torque: np.ndarray
    mesh: np.ndarray
    weights: np.ndarray | None = None
    weights_time_ns: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.time_ns = _time_array("time_ns", self.time_ns)
        n = len(self.time_ns)
        joints = len(JOINT_NAMES)
        for name, shape in (
            ("position", (n, joints)),
            ("velocity", (n, joints)),
            ("gear_bearing_accel", (n, 2)),
            ("pinion_bearing_accel", (n, 2)),
            ("gear_angular_accel", (n,)),
            ("pinion_angular_accel", (n,)),
            ("steady_torque", (n,)),
            ("torque_ripple", (n,)),
            ("drive_torque", (n,)),
            ("mesh", (n, None)),
        ):
            setattr(self, name, _float_array(name, getattr(self, name), shape))
        if (self.weights is None) != (self.weights_time_ns is None):
            raise ValueError("TickBatch: give weights and weights_time_ns together, or neither")
        if self.weights is not None:
            self.weights_time_ns = _time_array("weights_time_ns", self.weights_time_ns)
            m = len(self.weights_time_ns)
            self.weights = _float_array("weights", self.weights, (m, None))
            outside = m and (
                n == 0
                or self.weights_time_ns[0] < self.time_ns[0]
                or self.weights_time_ns[-1] > self.time_ns[-1]
            )
            if outside:
                raise ValueError(
                    "TickBatch.weights_time_ns: weights must lie within the batch's ticks "
                    "[time_ns[0], time_ns[-1]]"
                )

    def __len__(self) -> int:
        return len(self.time_ns)


def _tick_values(b: TickBatch) -> dict[str, dict[str, np.ndarray]]:
    """Which TickBatch column goes into which message field, per topic."""
    return {
        ENCODER.name: {"position": b.position, "velocity": b.velocity},
        GEAR_BEARING_IMU.name: {
            "linear_acceleration.x": b.gear_bearing_accel[:, 0],
            "linear_acceleration.y": b.gear_bearing_accel[:, 1],
        },
        PINION_BEARING_IMU.name: {
            "linear_acceleration.x": b.pinion_bearing_accel[:, 0],
            "linear_acceleration.y": b.pinion_bearing_accel[:, 1],
        },
        GEAR_ANGULAR_ACCEL.name: {"accel.angular.z": b.gear_angular_accel},
        PINION_ANGULAR_ACCEL.name: {"accel.angular.z": b.pinion_angular_accel},
        STEADY_TORQUE.name: {"wrench.torque.z": b.steady_torque},
        TORQUE_RIPPLE.name: {"wrench.torque.z": b.torque_ripple},
        DRIVE_TORQUE.name: {"wrench.torque.z": b.drive_torque},
        MESH.name: {"data": b.mesh},
    }


# --------------------------------------------------------------------------- MCAP bulk path


def _record_template(cid: int, template: CdrTemplate) -> bytes:
    length = MESSAGE_HEADER.size - 9 + len(template.data)
    return MESSAGE_HEADER.pack(0x05, length, cid, 0, 0, 0) + template.data


def _record_dtype(template: CdrTemplate, base: int, itemsize: int) -> np.dtype:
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


def open_bag(path: Path) -> _BulkWriter:
    """A new rosbag2 directory (MCAP, zstd chunks) opened for writing; never overwrites."""
    if path.exists():
        raise InputFileError(f"bag path exists already, not overwriting: {path}")
    if not path.parent.is_dir():
        raise InputFileError(f"parent directory of bag path does not exist: {path}")
    free = shutil.disk_usage(path.parent).free
    if free < MIN_FREE_BYTES:
        raise InputFileError(f"cannot create bag {path}: only {free // 2**20} MiB free there, "
                             f"{MIN_FREE_BYTES // 2**20} MiB needed to start")
    writer = _BulkWriter(path, version=rosbag2_metadata.VERSION,
                         storage_plugin=StoragePlugin.MCAP)
    # STORAGE = compression inside the MCAP chunks (what Foxglove and ros2 bag read);
    # FILE would compress the whole file into .mcap.zstd instead.
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.set_custom_data("gear_whine_ros.version", __version__)
    try:
        writer.open()
    except Exception as exc:
        raise InputFileError(f"cannot create bag {path}: {exc}") from None
    return writer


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


# --------------------------------------------------------------------------- writer


@dataclass(frozen=True)
class _Channel:
    spec: TopicSpec
    connection: Connection
    template: CdrTemplate
    base: int  # byte offset of this topic's record within a tick row (tick topics)
    record: bytes  # MCAP record template: header + CDR


class RigBagWriter:
    """Write rig ticks to a new rosbag2 directory (metadata.yaml + one zstd-chunked .mcap).

    Parameters
    ----------
    path : str | Path
        Bag directory to create; it must not exist, its parent must.
    mesh_fields : Sequence[str]
        Column names of `TickBatch.mesh` (label of /rig/mesh).
    weight_fields : Sequence[str] | None
        Column names of `TickBatch.weights`; None: no /fxlms/weights topic (until
        `set_weight_fields`).
    extra_topics : Sequence[TopicSpec]
        Topics written as serialized messages (`write_raw`), e.g. the graph's timing.

    Use as a context manager: the bag is closed and finalised (index, summary,
    metadata.yaml) when the block ends, also when it ends with an exception, so
    what was written is kept.
    """

    def __init__(
        self,
        path: str | Path,
        mesh_fields: Sequence[str] = MESH_FIELDS,
        weight_fields: Sequence[str] | None = None,
        extra_topics: Sequence[TopicSpec] = (),
    ) -> None:
        self.path = Path(path)
        self.mesh_fields = tuple(mesh_fields)
        self.weight_fields: tuple[str, ...] | None = None
        self._writer = open_bag(self.path)
        self._channels: dict[str, _Channel] = {}
        base = 0
        for spec in TICK_TOPICS:
            channel = self._add_channel(spec, topic_template(spec, self.mesh_fields), base)
            base += len(channel.record)
        self._tick_channels = [self._channels[s.name] for s in TICK_TOPICS]
        if weight_fields is not None:
            self.set_weight_fields(weight_fields)
        self._extra: dict[str, int] = {}
        for spec in extra_topics:
            conn = self._writer.add_connection(spec.name, spec.msgtype, typestore=TYPESTORE,
                                               offered_qos_profiles=[rosbags_qos(spec.qos)])
            self._extra[spec.name] = conn.id
        records = b"".join(c.record for c in self._tick_channels)
        self._tick_template = np.frombuffer(records, np.uint8)
        self._tick_dtypes = [
            _record_dtype(c.template, c.base, len(records)) for c in self._tick_channels
        ]
        self._buffer = np.empty((0, len(records)), dtype=np.uint8)
        self._sequence: dict[str, int] = dict.fromkeys((*self._channels, *self._extra), 0)
        self._last_time = 0
        self._closed = False

    def _add_channel(self, spec: TopicSpec, template: CdrTemplate, base: int = 0) -> _Channel:
        conn = self._writer.add_connection(spec.name, spec.msgtype, typestore=TYPESTORE,
                                           offered_qos_profiles=[rosbags_qos(spec.qos)])
        channel = _Channel(spec, conn, template, base, _record_template(conn.id, template))
        self._channels[spec.name] = channel
        return channel

    def set_weight_fields(self, fields: Sequence[str]) -> None:
        """Add /fxlms/weights with these column names (also after ticks were written: a
        recorder learns them from the first weights message)."""
        fields = tuple(fields)
        if self.weight_fields is not None:
            if fields != self.weight_fields:
                raise ValueError(f"weight fields {fields} differ from the bag's "
                                 f"{self.weight_fields}")
            return
        self.weight_fields = fields
        self._add_channel(FXLMS_WEIGHTS, topic_template(FXLMS_WEIGHTS, fields))
        if hasattr(self, "_sequence"):
            self._sequence[FXLMS_WEIGHTS.name] = 0

    def write_raw(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """One serialized message of an extra topic (at or after the ticks written)."""
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        cid = self._extra[topic]
        self._sequence[topic] += 1
        header = MESSAGE_HEADER.pack(0x05, MESSAGE_HEADER.size - 9 + len(data), cid,
                                      self._sequence[topic] % 2**32, log_time_ns, log_time_ns)
        self._writer.write_block(header + data, [(cid, np.array([log_time_ns], np.uint64),
                                                  np.array([0], np.uint64))])

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        ids = {name: c.connection.id for name, c in self._channels.items()} | self._extra
        return {name: self._writer.counts[cid] for name, cid in ids.items()}

    def _check(self, batch: TickBatch) -> None:
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        if not isinstance(batch, TickBatch):
            raise ValueError(f"write() needs a TickBatch, got {type(batch).__name__}")
        if batch.mesh.shape[1] != len(self.mesh_fields):
            raise ValueError(
                f"TickBatch.mesh: need {len(self.mesh_fields)} columns (mesh_fields), "
                f"got {batch.mesh.shape[1]}"
            )
        if batch.weights is not None:
            if self.weight_fields is None:
                raise ValueError("TickBatch.weights given but the writer has no weight_fields")
            if batch.weights.shape[1] != len(self.weight_fields):
                raise ValueError(
                    f"TickBatch.weights: need {len(self.weight_fields)} columns "
                    f"(weight_fields), got {batch.weights.shape[1]}"
                )
        if len(batch) and batch.time_ns[0] < self._last_time:
            raise ValueError(
                f"TickBatch.time_ns starts at {batch.time_ns[0]} ns, before the last "
                f"tick written ({self._last_time} ns): times must not decrease"
            )

    def _next_sequence(self, name: str, n: int) -> np.ndarray:
        # MCAP sequence: per-channel counter from 1 (as publishers count), so gaps show.
        first = self._sequence[name]
        self._sequence[name] += n
        return np.arange(first + 1, first + n + 1, dtype=np.uint64) % 2**32

    def write(self, batch: TickBatch) -> None:
        """Write all ticks of `batch` (and its weights, in time order) to the bag."""
        self._check(batch)
        n, t = len(batch), batch.time_ns
        if n == 0:
            return
        values = _tick_values(batch)
        w_rows, w_time, w_pos = self._weight_rows(batch)
        storage = cast(_BulkMcapStorage, self._writer.storage)
        tick_len, w_len = len(self._tick_template), w_rows.shape[1]
        a = 0
        while a < n:  # one block per chunk: its rows stay in cache while filled
            b = min(n, a + max(1, (CHUNK_BYTES - storage.pending_bytes) // tick_len))
            rows = self._tick_rows(t, values, a, b)
            j0, j1 = np.searchsorted(w_pos, [a, b], side="right")
            pieces: list[np.ndarray] = []
            cursor = 0
            for j in range(j0, j1):
                pieces += [rows[cursor : w_pos[j] - a], w_rows[j]]
                cursor = int(w_pos[j] - a)
            pieces.append(rows[cursor:])
            ticks = np.arange(b - a)
            row_start = ticks * tick_len + w_len * np.searchsorted(
                w_pos[j0:j1] - a, ticks, side="right"
            )
            index = [(c.connection.id, t[a:b], row_start + c.base) for c in self._tick_channels]
            if j1 > j0:
                w_offsets = (w_pos[j0:j1] - a) * tick_len + np.arange(j1 - j0) * w_len
                w_id = self._channels[FXLMS_WEIGHTS.name].connection.id
                index.append((w_id, w_time[j0:j1], w_offsets))
            self._writer.write_block(b"".join(pieces), index)
            a = b
        self._last_time = int(t[-1])

    def _tick_rows(
        self, t: np.ndarray, values: Mapping[str, Mapping[str, np.ndarray]], a: int, b: int
    ) -> np.ndarray:
        """Ticks a..b-1 as MCAP records, one tick per row (in a reused buffer)."""
        if len(self._buffer) < b - a:
            self._buffer = np.empty((b - a, len(self._tick_template)), dtype=np.uint8)
        rows = self._buffer[: b - a]
        rows[:] = self._tick_template
        for c, dtype in zip(self._tick_channels, self._tick_dtypes, strict=True):
            rec = rows.view(dtype)[:, 0]
            rec["sequence"] = self._next_sequence(c.spec.name, b - a)
            rec["log_time"] = rec["publish_time"] = t[a:b]
            tick_values = {path: v[a:b] for path, v in values[c.spec.name].items()}
            _fill_fields(rec, c.template.stamp_offset, t[a:b], tick_values)
        return rows

    def _weight_rows(self, batch: TickBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weights as MCAP records, their times, and the tick index each one follows + 1."""
        if batch.weights is None or not len(batch.weights):
            return np.empty((0, 0), np.uint8), np.empty(0, np.int64), np.empty(0, np.int64)
        w = self._channels[FXLMS_WEIGHTS.name]
        w_time = cast(np.ndarray, batch.weights_time_ns)
        w_rows = np.empty((len(w_time), len(w.record)), dtype=np.uint8)
        w_rows[:] = np.frombuffer(w.record, np.uint8)
        rec = w_rows.view(_record_dtype(w.template, 0, len(w.record)))[:, 0]
        rec["sequence"] = self._next_sequence(FXLMS_WEIGHTS.name, len(w_time))
        rec["log_time"] = rec["publish_time"] = w_time
        rec["data"] = batch.weights
        # A weight row goes right after the last tick at or before its time.
        return w_rows, w_time, np.searchsorted(batch.time_ns, w_time, side="right")

    def close_chunk(self) -> None:
        """Write what is buffered to disk as a complete chunk now (a recorder's timer): a
        killed writer loses at most what came after the last closed chunk."""
        storage = cast(_BulkMcapStorage, self._writer.storage)
        if storage.pending_bytes:
            storage.close_chunk()

    def abort(self) -> None:
        """After a write error (disk full): close the file as it is, without a summary;
        the closed chunks on disk stay readable by `gear-whine bag repair`."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):  # the file is as complete as the disk let it be
            cast(_BulkMcapStorage, self._writer.storage).bio.close()

    def close(self) -> None:
        """Finalise the bag (chunk, index, summary, metadata.yaml); safe to call twice."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> RigBagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Unlike rosbags' Writer (which aborts and leaves no index or metadata.yaml),
        # finalise on errors too: a simulation that fails late keeps its recording.
        self.close()


# --------------------------------------------------------------------------- reader


def _stamp_ns(sec: np.ndarray, nanosec: np.ndarray) -> np.ndarray:
    return sec.astype(np.int64) * _NS_PER_S + nanosec.astype(np.int64)


def _decode_fast(msg0: object, raws: list[bytes], paths: Sequence[str]) -> dict[str, Any] | None:
    """Decode all messages at once if they share the first message's layout, else None.

    Every byte outside the stamp and the value fields must equal the first message's:
    then all messages parse exactly like it, so the values sit at the same offsets.
    """
    try:
        template = make_template(msg0, paths)
    except ValueError:
        return None
    size = len(template.data)
    # Bytes 0-1 name the encoding (CDR little endian here); 2-3 are options that some
    # serializers use for trailing padding, which then shows in the length.
    if raws[0][:2] != template.data[:2] or set(map(len, raws)) != {size}:
        return None
    rows = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), size)
    if np.any((rows != rows[0]) & ~template.value_mask()):
        return None
    rec = rows.view(template.dtype())[:, 0]
    out: dict[str, Any] = {}
    if template.stamp_offset is not None:
        out["stamp_ns"] = _stamp_ns(rec["stamp_sec"], rec["stamp_nanosec"])
    for path, (_, shape) in template.fields.items():
        out[path] = np.zeros((len(raws), 0)) if shape == (0,) else rec[path].copy()
    return out


def _deserialize(raw: bytes, msgtype: str) -> object:
    """deserialize_cdr, tolerating the up to 7 trailing padding bytes rclpy appends.

    rclpy (Fast CDR) pads some messages to an 8-byte end (e.g. JointState); rosbags
    insists on the exact size. ros2 bag records those bytes as they are.
    """
    try:
        return TYPESTORE.deserialize_cdr(raw, msgtype)
    except SerdeError:
        for cut in range(1, 8):
            try:
                return TYPESTORE.deserialize_cdr(raw[:-cut], msgtype)
            except SerdeError:
                continue
        raise


def _decode_slow(msgtype: str, raws: list[bytes], paths: Sequence[str]) -> dict[str, Any]:
    msgs = [_deserialize(r, msgtype) for r in raws]
    out: dict[str, Any] = {}
    if hasattr(msgs[0], "header"):
        stamps = [m.header.stamp for m in msgs]  # type: ignore[attr-defined]
        out["stamp_ns"] = np.array([s.sec * _NS_PER_S + s.nanosec for s in stamps], np.int64)
    for path in paths:
        try:
            out[path] = np.array([_get(m, path) for m in msgs], dtype=np.float64)
        except ValueError:
            raise InputFileError(f"{msgtype}: {path} changes length between messages") from None
    return out


def _decode_topic(msgtype: str, times: list[int], raws: list[bytes]) -> dict[str, Any]:
    out: dict[str, Any] = {"msgtype": msgtype, "time_ns": np.array(times, dtype=np.int64)}
    paths = VALUE_PATHS.get(msgtype)
    if paths is None or not raws:
        return out  # a type this module does not know: times only
    msg0 = _deserialize(raws[0], msgtype)
    out.update(_decode_fast(msg0, raws, paths) or _decode_slow(msgtype, raws, paths))
    if msgtype == "sensor_msgs/msg/JointState":
        out["name"] = tuple(msg0.name)  # type: ignore[attr-defined]
    if msgtype == "std_msgs/msg/Float64MultiArray":
        dims = msg0.layout.dim  # type: ignore[attr-defined]
        fields = parse_layout_label(dims[0].label) if dims else ()
        out["fields"] = fields
        data = out["data"]
        if len(fields) == data.shape[1]:
            out["columns"] = {f: data[:, i] for i, f in enumerate(fields)}
    return out


def read_rig_bag(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a rig bag into numpy arrays, per topic.

    Returns
    -------
    dict
        Topic name -> dict with ``msgtype``, ``time_ns`` (log time [ns], (M,) int64),
        ``stamp_ns`` (header.stamp [ns]) for stamped types, and one array per field
        path of `VALUE_PATHS` (e.g. ``"linear_acceleration.x"`` (M,), ``"position"``
        (M, 4)). JointState adds ``name``; Float64MultiArray adds ``fields`` (from
        the layout label) and, when the label names every column, ``columns`` (field
        name -> (M,) array). Topics of other types, or without messages, have
        ``msgtype`` and ``time_ns`` only.

    Raises
    ------
    InputFileError
        The bag is missing, corrupt or not a rosbag2 bag.
    """
    bag = read_bag(path)
    out = {}
    for name, info in bag.topics.items():
        if info.message_encoding != "cdr" and info.msgtype in VALUE_PATHS:
            raise InputFileError(f"{path}: topic {name} is {info.message_encoding!r}-encoded, "
                                 "not cdr")
        idx = bag.indices(name)
        try:
            out[name] = _decode_topic(info.msgtype, bag.time_ns[idx].tolist(),
                                      [bag.data[i] for i in idx])
        except InputFileError:
            raise
        except Exception as exc:  # CDR that does not parse as its type: the data is bad
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise InputFileError(f"{path}: topic {name} does not decode as {info.msgtype} "
                                 f"({reason})") from None
    return out
