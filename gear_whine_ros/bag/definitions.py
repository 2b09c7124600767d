"""Which copy of a schema or channel record a salvage reading believes.

An MCAP file may hold a schema or channel record several times (spec: any two with
the same id must be identical): outside chunks in the data section, inside chunks and
again in the summary. A damaged copy renames a topic or retypes it, and nothing in
the record itself shows it: only a CRC over it (the data section's, its chunk's or the
summary's) or another copy can. So a definition is believed when

* a copy lies where a CRC was computed and matched (two such copies that differ: the
  file contradicts itself, nothing is believed), or, where the writer computed no CRC,
* it has at least two copies, all identical.

Copies that differ from the believed one are damaged and left out, and so is a chunk
(without a CRC of its own) that holds one. A definition nothing can confirm is left
out when no kept message or channel uses it; when one does, the file is refused for
repair (`McapFile.refusal`): its messages would be kept under a name or type that may
not be theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gear_whine_ros.bag.mcap_reader import McapFile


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

    def __hash__(self) -> int:  # metadata is a dict: hash what identifies the channel
        return hash((self.id, self.schema_id, self.topic, self.message_encoding))


@dataclass(frozen=True)
class Copy:
    """One schema or channel record as read, and where."""

    record: Schema | Channel
    offset: int  # of the record; for one inside a chunk, of the chunk
    place: str  # "data" (outside chunks), "chunk" or "summary"
    checked: bool = False  # inside a chunk whose own CRC was computed and matched


def _checked(m: McapFile, copy: Copy) -> bool:
    """Whether a matching CRC covers this copy."""
    if copy.place == "summary":
        return m.summary_crc is True
    return m.data_crc is True or (copy.place == "chunk" and copy.checked)


def _what(record: Schema | Channel) -> str:
    if isinstance(record, Schema):
        return f"schema {record.id} ({record.name!r})"
    return f"channel {record.id} ({record.topic!r})"


def _believe(m: McapFile, copies: list[Copy]) -> Schema | Channel | None:
    """The definition one id's copies agree on, None if nothing confirms one."""
    checked = {c.record for c in copies if _checked(m, c)}
    if len(checked) > 1:
        places = ", ".join(f"byte {c.offset}" for c in copies if _checked(m, c))
        m.refuse(f"{_what(copies[0].record)} has CRC-checked copies that differ (at {places})")
        return None
    if checked:
        return checked.pop()
    if len(copies) >= 2 and len({c.record for c in copies}) == 1:
        return copies[0].record
    return None


def _by_id(copies: list[Copy]) -> dict[tuple[type, int], list[Copy]]:
    groups: dict[tuple[type, int], list[Copy]] = {}
    for copy in copies:
        groups.setdefault((type(copy.record), copy.record.id), []).append(copy)
    return groups


def conflicting(copies: list[Copy]) -> str | None:
    """What the strict reading refuses: two copies of one id that differ, or None."""
    for first, *others in _by_id(copies).values():
        other = next((c for c in others if c.record != first.record), None)
        if other is not None:
            return (f"{_what(first.record)} is defined twice, differently (at bytes "
                    f"{first.offset} and {other.offset})")
    return None


def settle(m: McapFile) -> None:
    """Keep in `m` only the definitions the copies confirm, and what they allow.

    Replaces `m.schemas` and `m.channels` by the believed definitions (by id), drops
    the chunks that hold a damaged copy and notes each damaged copy in `m.problems`.
    Where a kept message depends on a definition nothing confirms, `m.refusal` says so
    and the definition stays as first read: what salvage shows is what is there.
    """
    first_read = {Schema: dict(m.schemas), Channel: dict(m.channels)}
    tables: dict[type, dict] = {Schema: {}, Channel: {}}
    unconfirmed: list[Copy] = []
    for copies in _by_id(m.copies).values():
        record = _believe(m, copies)
        if record is None:
            unconfirmed.append(copies[0])
            continue
        tables[type(record)][record.id] = record
        for copy in copies:
            if copy.record != record:
                m.problems.append(f"{_what(copy.record)} at byte {copy.offset} differs from "
                                  "its confirmed copies: damaged, left out")
                if copy.place == "chunk":
                    m.drop_chunk(copy.offset)
    used = set(m.channel_ids)
    channels_first = sorted(unconfirmed, key=lambda c: isinstance(c.record, Schema))
    for copy in channels_first:
        record = copy.record
        needed = (record.id in used if isinstance(record, Channel)
                  else any(c.schema_id == record.id for c in tables[Channel].values()))
        if needed:
            m.refuse(f"{_what(record)} at byte {copy.offset} has no CRC over it and no copy "
                     "to check it against: it may be damaged")
            tables[type(record)][record.id] = record
        else:
            m.problems.append(f"{_what(record)} at byte {copy.offset}: unconfirmed and "
                              "unused, left out")
    for cid in used - tables[Channel].keys():  # its copies were read out of frame
        m.refuse(f"channel {cid}: its definition was read where the framing was lost")
        tables[Channel][cid] = first_read[Channel][cid]
    for channel in tables[Channel].values():
        sid = channel.schema_id
        if sid and sid not in tables[Schema]:
            m.refuse(f"{_what(channel)} uses schema {sid}, which no confirmed record defines")
            if sid in first_read[Schema]:
                tables[Schema][sid] = first_read[Schema][sid]
    m.schemas = dict(sorted(tables[Schema].items()))
    m.channels = dict(sorted(tables[Channel].items()))
