"""The plant's per-tick messages as serialized CDR bytes, patched into fixed templates.

Building seven message objects per tick and letting rclpy serialize them costs more
than the tick's physics (measured on a 2-core VM: 240-305 us per tick with message objects,
150-175 us with patched byte templates). The templates are the bag writer's
(`bag.cdr_template.topic_template`): the same bytes as the offline runner's bags, with no
uninitialised padding, so a lock-step run gives byte-identical messages every time.
rclpy publishes bytes as they are (`Publisher.publish(bytes)`), and subscribers see
ordinary messages.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from rclpy.serialization import deserialize_message

from gear_whine_ros.bag.cdr_template import CdrTemplate, topic_template
from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    JOINT_NAMES,
    MESH_FIELDS,
    STEADY_TORQUE,
    TOPICS_BY_NAME,
    TORQUE_RIPPLE,
    TopicSpec,
)
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.row_fields import ROW_FIELDS
from gear_whine_ros.ros.messages import message_class, stamp_ns

_STAMP = struct.Struct("<iI")
# Every stamped rig message starts with its std_msgs/Header: after the 4-byte CDR
# encapsulation header come header.stamp.sec (int32) and .nanosec (uint32).
HEADER_STAMP_OFFSET = 4



class _Patch:
    """One template and the struct writes that fill it for a tick."""

    def __init__(self, template: CdrTemplate, fields: Sequence[tuple[str, int, int]]) -> None:
        self.buffer = bytearray(template.data)
        self.stamp_offset = template.stamp_offset
        self.writes = [(struct.Struct(f"<{n}d"), template.fields[path][0], column, n)
                       for path, column, n in fields]

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        buf = self.buffer
        if self.stamp_offset is not None:
            _STAMP.pack_into(buf, self.stamp_offset, *divmod(stamp_ns, 1_000_000_000))
        for packer, offset, column, n in self.writes:
            packer.pack_into(buf, offset, *values[column : column + n])
        return bytes(buf)


class TickWire:
    """Serialized sensor, ground-truth and torque messages of one tick."""

    def __init__(self, mesh_fields: Sequence[str] = MESH_FIELDS) -> None:
        if len(mesh_fields) != kn.N_OUT - kn.O_MESH:
            raise ValueError(f"mesh_fields: need {kn.N_OUT - kn.O_MESH} names, "
                             f"got {len(mesh_fields)}")
        self._sensors = {name: _Patch(topic_template(TOPICS_BY_NAME[name], mesh_fields), fields)
                         for name, fields in ROW_FIELDS.items()}
        self._torques = {spec.name: _Patch(topic_template(spec), (("wrench.torque.z", 0, 1),))
                         for spec in (STEADY_TORQUE, TORQUE_RIPPLE, DRIVE_TORQUE)}

    def sensor(self, topic: str, stamp_ns: int, row: Sequence[float]) -> bytes:
        """The message of a sensor topic (row_fields.SENSOR_TOPICS) from a kernel output row."""
        return self._sensors[topic].encode(stamp_ns, row)

    def torque(self, topic: str, stamp_ns: int, value: float) -> bytes:
        """A WrenchStamped torque [N m] on /drive/steady_torque, torque_ripple or torque."""
        return self._torques[topic].encode(stamp_ns, (value,))


def stamp_of(data: bytes) -> int | None:
    """header.stamp [ns] of a serialized stamped rig message, None if too short."""
    if len(data) < HEADER_STAMP_OFFSET + _STAMP.size:
        return None
    sec, nanosec = _STAMP.unpack_from(data, HEADER_STAMP_OFFSET)
    return sec * 1_000_000_000 + nanosec


class TemplateReader:
    """Read stamp and values of a serialized message laid out like a template, fast.

    A message matches when it has the template's length and every byte outside the
    stamp and the value fields equals the template's (frame, names, sequence lengths):
    then the values sit at the template's offsets. Anything else (another publisher's
    frame id, rclpy's trailing padding, another encapsulation) returns None, and the
    caller deserialises it the ordinary way.
    """

    def __init__(self, template: CdrTemplate, paths: Sequence[str]) -> None:
        self.size = len(template.data)
        constant = np.concatenate(([False], ~template.value_mask(), [False])).astype(np.int8)
        edges = np.diff(constant)  # +1 where a run of constant bytes starts, -1 past its end
        self.constant = [(int(a), int(b), template.data[a:b]) for a, b in
                         zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True)]
        self.stamp_offset = template.stamp_offset
        self.reads = [(struct.Struct(f"<{max(1, int(np.prod(template.fields[p][1])))}d"),
                       template.fields[p][0]) for p in paths]

    def read(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        if len(data) != self.size:
            return None
        for a, b, const in self.constant:
            if data[a:b] != const:
                return None
        stamp = 0
        if self.stamp_offset is not None:
            sec, nanosec = _STAMP.unpack_from(data, self.stamp_offset)
            stamp = sec * 1_000_000_000 + nanosec
        values: tuple[float, ...] = ()
        for unpacker, offset in self.reads:
            values += unpacker.unpack_from(data, offset)
        return stamp, values


class MessageReader:
    """Stamp and float fields of a rig topic's serialized messages, fast or the ordinary way.

    Messages laid out like the plant's templates are read in place (TemplateReader);
    others are deserialised with rclpy and their fields taken by name. A message that
    cannot be decoded, has other joint names or sequences of another length gives None
    (the caller holds its output and reports it).
    """

    def __init__(self, spec: TopicSpec, paths: Sequence[str]) -> None:
        self.spec = spec
        self.paths = tuple(paths)
        self.fast = TemplateReader(topic_template(spec), self.paths)
        self.sizes = [struct.calcsize(s.format) // 8 for s, _ in self.fast.reads]

    def read(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        fast = self.fast.read(data)
        return fast if fast is not None else self._slow(data)

    def _slow(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        try:
            msg = deserialize_message(data, message_class(self.spec.msgtype))
        except Exception:  # any decoding failure: a malformed message
            return None
        if self.spec.msgtype == "sensor_msgs/msg/JointState" and \
                tuple(msg.name) != JOINT_NAMES:
            return None
        values: list[float] = []
        for path, size in zip(self.paths, self.sizes, strict=True):
            value = msg
            for part in path.split("."):
                value = getattr(value, part)
            items = [value] if isinstance(value, float) else list(value)
            if len(items) != size:
                return None
            values += items
        stamp = stamp_ns(msg.header.stamp) if hasattr(msg, "header") else 0
        return stamp, tuple(float(v) for v in values)
