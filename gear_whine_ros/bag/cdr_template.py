"""CDR byte templates of the rig's messages: one serialized message per topic plus the
offsets of the values that change, so a batch of messages is filled with numpy.

The templates are built with rosbags' serializer, so the bytes are those any ROS 2
reader expects, with no uninitialised padding: the same samples give the same bytes in
the offline runner's bags and on the node graph's wire.
"""

from __future__ import annotations

import copy
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from gear_whine_ros.contract.topics import (
    JOINT_NAMES,
    TopicSpec,
    layout_label,
)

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
NS_PER_S = 1_000_000_000


def get_path(obj: object, path: str) -> Any:
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


def _set(obj: object, path: str, value: object) -> None:
    *parents, last = path.split(".")
    setattr(get_path(obj, ".".join(parents)) if parents else obj, last, value)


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
        fill_fields(rows.view(self.dtype())[:, 0], self.stamp_offset, time_ns, values)
        return rows


def fill_fields(
    rec: np.ndarray, stamped: int | None, time_ns: np.ndarray, values: Mapping[str, np.ndarray]
) -> None:
    if stamped is not None:
        rec["stamp_sec"] = time_ns // NS_PER_S
        rec["stamp_nanosec"] = time_ns % NS_PER_S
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
        current = get_path(message, path)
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
