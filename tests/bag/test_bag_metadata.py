"""The bags' rosbag2 metadata as rosbag2 of Humble, Jazzy and Kilted reads it.

Each distribution's reader is written down here as the rules its source applies:
yaml-cpp conversions, field by field, per metadata version (ros2/rosbag2; file and
branch at each rule). Every metadata text this project writes (metadata.yaml of the
offline runner's, the raw writer's and a repaired bag; the MCAP file's `rosbag2`
metadata record; the channels' `offered_qos_profiles`) must pass all three. A
version-9 file (the profiles as a YAML list) must fail Humble's rules, or the rules
would prove nothing. The project's reader and rosbags' (which parses metadata.yaml
on its own) must read the bags as written.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.bag.mcap_reader import read_mcap
from gear_whine_ros.bag.mcap_storage import rosbags_qos
from gear_whine_ros.bag.raw_writer import RawBagWriter
from gear_whine_ros.bag.repair import repair
from gear_whine_ros.bag.rig_bag import RigBagWriter
from gear_whine_ros.bag.tick_batch import TickBatch
from gear_whine_ros.contract.topics import (
    RIG_TIMING,
    TICK_TOPICS,
    TOPICS_BY_NAME,
    layout_label,
)
from tests.bag.synthetic_ticks import tick_batch

SPECS = {**TOPICS_BY_NAME, RIG_TIMING.name: RIG_TIMING}


class RefusedError(Exception):
    """What yaml-cpp throws (TypedBadConversion, InvalidNode): rosbag2 cannot open it."""


# ------------------------------------------------------------------ yaml-cpp's as<T>()

def _get(node: object, key: str) -> object:
    # node[key] of a missing key, or of a node that is no map, is an invalid node: as<T>
    # on it throws.
    if not isinstance(node, dict) or key not in node:
        raise RefusedError(f"no {key!r}")
    return node[key]


def as_string(node: object, key: str) -> str:
    # yaml-cpp as_if<std::string>: a scalar's text; "null" for null; a map or sequence throws.
    value = _get(node, key)
    if isinstance(value, (dict, list)):
        raise RefusedError(f"{key!r} is a {type(value).__name__}, not a string")
    return "null" if value is None else str(value)


def as_int(node: object, key: str, low: int = -(2**31), high: int = 2**31 - 1) -> int:
    # convert<int>/<uint64_t>: an integer scalar in range (not 1.0, not true).
    value = _get(node, key)
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise RefusedError(f"{key!r} = {value!r} is not an integer in [{low}, {high}]")
    return value


def as_uint64(node: object, key: str) -> int:
    return as_int(node, key, 0, 2**64 - 1)


def as_bool(node: object, key: str) -> bool:
    # convert<bool>: true/false, yes/no, on/off, y/n in any of their cases.
    value = _get(node, key)
    words = {"y", "yes", "true", "on", "n", "no", "false", "off"}
    if not (isinstance(value, bool) or (isinstance(value, str) and value.lower() in words)):
        raise RefusedError(f"{key!r} = {value!r} is not a bool")
    return bool(value)


def as_sequence(node: object, key: str) -> list:
    value = _get(node, key)
    if not isinstance(value, list):
        raise RefusedError(f"{key!r} is not a sequence")
    return value


def _load(text: str) -> object:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RefusedError(f"not YAML: {exc}") from None


# ------------------------------------------------------------------ Humble

def _profiles(text: str) -> list:
    """The profiles of an offered_qos_profiles text, as both parsers read it: "" is
    none, else YAML that must be a sequence."""
    if not text:
        return []
    profiles = _load(text)
    if not isinstance(profiles, list):
        raise RefusedError("offered_qos_profiles is not a sequence")
    return profiles


def humble_qos(text: str) -> None:
    """The player's parse of offered_qos_profiles (humble):
    rosbag2_transport/src/rosbag2_transport/player.cpp (YAML::Load, then
    as<std::vector<Rosbag2QoS>>) and rosbag2_transport/src/rosbag2_transport/qos.cpp
    (convert<Rosbag2QoS>::decode, convert<rmw_time_t>::decode). An empty text is the
    default profile."""
    for p in _profiles(text):
        for key in ("history", "reliability", "durability", "liveliness", "depth"):
            as_int(p, key)  # policies as numbers only: node["history"].as<int>()
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            as_uint64(_get(p, key), "sec")
            as_uint64(_get(p, key), "nsec")
        as_bool(p, "avoid_ros_namespace_conventions")


def _stamps_and_files(info: dict, version: int) -> None:
    """The fields every version since 5 reads alike (humble: metadata_io.cpp; jazzy and
    rolling: yaml.hpp, convert<BagMetadata>::decode and convert<FileInformation>)."""
    as_string(info, "storage_identifier")
    as_uint64(_get(info, "duration"), "nanoseconds")
    as_uint64(_get(info, "starting_time"), "nanoseconds_since_epoch")
    as_uint64(info, "message_count")
    for path in as_sequence(info, "relative_file_paths"):
        if isinstance(path, (dict, list)):
            raise RefusedError("relative_file_paths holds a non-string")
    if version >= 3:  # "fields introduced by rosbag2_compression"
        as_string(info, "compression_format")
        as_string(info, "compression_mode")
    if version >= 5:
        for f in as_sequence(info, "files"):
            as_string(f, "path")
            as_uint64(_get(f, "starting_time"), "nanoseconds_since_epoch")
            as_uint64(_get(f, "duration"), "nanoseconds")
            as_uint64(f, "message_count")


def humble(info: dict) -> None:
    """rosbag2 humble (d256a5b): rosbag2_storage/src/rosbag2_storage/metadata_io.cpp,
    convert<BagMetadata>::decode and the structs it decodes. The version is read and
    not bounded: a newer one is read by these rules; fields not named are ignored."""
    version = as_int(info, "version")
    _stamps_and_files(info, version)
    for entry in as_sequence(info, "topics_with_message_count"):
        topic = _get(entry, "topic_metadata")
        for key in ("name", "type", "serialization_format"):
            as_string(topic, key)
        if version >= 4:  # node["offered_qos_profiles"].as<std::string>()
            humble_qos(as_string(topic, "offered_qos_profiles"))
        as_uint64(entry, "message_count")


# ------------------------------------------------------------------ Jazzy, Kilted

def jazzy_qos_profile(p: object) -> None:
    """rosbag2_storage/src/rosbag2_storage/qos.cpp (jazzy), convert<rclcpp::QoS>::decode:
    policies as numbers if history is an integer in [SYSTEM_DEFAULT, UNKNOWN] (0..3),
    else as names (rmw_*_from_str takes any string); depth only for keep_last."""
    history = _get(p, "history")
    numbers = isinstance(history, int) and not isinstance(history, bool) and 0 <= history <= 3
    for key in ("history", "reliability", "durability", "liveliness"):
        (as_int if numbers else as_string)(p, key)
    if history in (1, "keep_last"):  # RMW_QOS_POLICY_HISTORY_KEEP_LAST
        as_int(p, "depth")
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        as_uint64(_get(p, key), "sec")
        as_uint64(_get(p, key), "nsec")
    as_bool(p, "avoid_ros_namespace_conventions")


def jazzy_qos_text(text: str) -> None:
    """qos.cpp (jazzy), to_rclcpp_qos_vector: "" is no profile, else YAML::Load and
    convert<std::vector<rclcpp::QoS>>::decode (a sequence)."""
    for p in _profiles(text):
        jazzy_qos_profile(p)


def jazzy(info: dict) -> None:
    """rosbag2 jazzy (64717ee): rosbag2_storage/include/rosbag2_storage/yaml.hpp,
    convert<BagMetadata>/<TopicMetadata>::decode; no bound on the version."""
    version = as_int(info, "version")
    _stamps_and_files(info, version)
    for entry in as_sequence(info, "topics_with_message_count"):
        topic = _get(entry, "topic_metadata")
        for key in ("name", "type", "serialization_format"):
            as_string(topic, key)
        if version >= 9:  # decode_for_version<std::vector<rclcpp::QoS>>: a sequence
            for p in as_sequence(topic, "offered_qos_profiles"):
                jazzy_qos_profile(p)
        elif version >= 4:  # as<std::string>, then to_rclcpp_qos_vector
            jazzy_qos_text(as_string(topic, "offered_qos_profiles"))
        if version >= 7:
            as_string(topic, "type_description_hash")
        as_uint64(entry, "message_count")
    if version >= 6:  # as<std::unordered_map<std::string, std::string>>: a map, or null
        custom = _get(info, "custom_data")
        if custom is not None and not (isinstance(custom, dict) and all(
                not isinstance(v, (dict, list)) for kv in custom.items() for v in kv)):
            raise RefusedError("custom_data is not a map of strings")
    if version >= 8:
        as_string(info, "ros_distro")


# Kilted: the snapshot's rolling (25304dd, 2024-10-16; Kilted branched from rolling in
# 2025) has yaml.hpp, metadata_io.cpp, qos.cpp and mcap_storage.cpp identical to jazzy's,
# and Kilted's rosbag2_storage changelog (0.30.0-0.32.0) lists no metadata change.
kilted = jazzy

DISTRIBUTIONS: dict[str, Callable[[dict], None]] = {
    "humble": humble, "jazzy": jazzy, "kilted": kilted}


def check_bag(bag: Path) -> None:
    """Every metadata text of a bag against every distribution's rules."""
    doc = _load((bag / "metadata.yaml").read_text())
    info = _get(doc, "rosbag2_bagfile_information")
    for rules in DISTRIBUTIONS.values():
        rules(info)
    for mcap in (bag / name for name in info["relative_file_paths"]):
        m = read_mcap(mcap)
        for channel in m.channels.values():
            text = channel.metadata.get("offered_qos_profiles", "")
            # humble: rosbag2_storage_mcap/src/mcap_storage.cpp hands the channel's text
            # to the player; jazzy: the same file parses it with to_rclcpp_qos_vector.
            humble_qos(text)
            jazzy_qos_text(text)
        # jazzy, mcap_storage.cpp read_metadata: the `rosbag2` metadata record's
        # serialized_metadata, decoded as convert<BagMetadata> (humble does not read it).
        record = _rosbag2_record(mcap.read_bytes())
        if record is not None:
            jazzy(_load(record))
            kilted(_load(record))


def _rosbag2_record(data: bytes) -> str | None:
    """serialized_metadata of the MCAP metadata record named rosbag2, if there is one."""
    import struct

    pos = 8
    while pos + 9 <= len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        body = data[pos + 9 : pos + 9 + length]
        if op == 0x0C:
            n = struct.unpack_from("<I", body)[0]
            if body[4 : 4 + n] == b"rosbag2":
                rest = body[4 + n + 4 :]  # the map's byte length, then key, value
                k = struct.unpack_from("<I", rest)[0]
                assert rest[4 : 4 + k] == b"serialized_metadata"
                v = struct.unpack_from("<I", rest, 4 + k)[0]
                return rest[8 + k : 8 + k + v].decode("utf-8")
        pos += 9 + length
    return None


# ------------------------------------------------------------------ bags

def _ticks(first: int, n: int) -> TickBatch:
    i = np.arange(first, first + n)
    col = lambda k: np.cos(i * (k + 1)) * (k + 1)  # noqa: E731
    w = i[i % 25 == 24]
    return tick_batch(col, i * 100_000, np.column_stack([w * 0.5, w * 0.25]), w * 100_000)


def _timing(value: float) -> bytes:
    t = TYPESTORE.types
    dim = t["std_msgs/msg/MultiArrayDimension"](layout_label(("ticks",)), 1, 1)
    msg = t["std_msgs/msg/Float64MultiArray"](t["std_msgs/msg/MultiArrayLayout"]([dim], 0),
                                              np.array([value]))
    return bytes(TYPESTORE.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The offline runner's and the recorder's writer, the raw writer, a repaired bag."""
    root = tmp_path_factory.mktemp("metadata")
    rig = root / "rig"
    with RigBagWriter(rig, weight_fields=("w_re_1", "w_im_1"),
                      extra_topics=(RIG_TIMING,)) as writer:
        for k in range(3):
            writer.write(_ticks(100 * k, 100))
            writer.write_raw(RIG_TIMING.name, (100 * k + 99) * 100_000, _timing(k))
            writer.close_chunk()
    raw = root / "raw"
    source = read_bag(rig)
    with RawBagWriter(raw, tuple(SPECS[t] for t in source.topic_names)) as writer:
        for i in range(len(source.data)):
            writer.write(source.topic_names[source.topic_of[i]], int(source.time_ns[i]),
                         source.data[i])
    repaired = root / "repaired"
    shutil.copytree(rig, repaired)
    (repaired / "metadata.yaml").unlink()
    data = (repaired / "rig.mcap").read_bytes()
    (repaired / "rig.mcap").write_bytes(data[: len(data) * 3 // 4])  # a killed recorder
    repair(repaired)
    return {"rig": rig, "raw": raw, "repaired": repaired}


@pytest.mark.parametrize("name", ["rig", "raw", "repaired"])
def test_every_distribution_reads_the_metadata(bags: dict[str, Path], name: str) -> None:
    bag = bags[name]
    check_bag(bag)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 8
    assert all(isinstance(t["topic_metadata"]["offered_qos_profiles"], str)
               for t in info["topics_with_message_count"])


def test_the_rules_refuse_what_humble_cannot_read(tmp_path: Path, bags: dict[str, Path]) -> None:
    """Version 9 (profiles as a list), as rosbags and Jazzy write it, fails Humble's rules
    and passes Jazzy's; version 8 without ros_distro fails Jazzy's."""
    v9 = tmp_path / "v9"
    with Writer(v9, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection("/rig/encoder", "sensor_msgs/msg/JointState", typestore=TYPESTORE,
                         offered_qos_profiles=[rosbags_qos(TOPICS_BY_NAME["/rig/encoder"].qos)])
    info = yaml.safe_load((v9 / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    with pytest.raises(RefusedError, match="offered_qos_profiles' is a list"):
        humble(info)
    jazzy(info)
    ours = yaml.safe_load((bags["rig"] / "metadata.yaml").read_text())
    info = ours["rosbag2_bagfile_information"]
    del info["ros_distro"]
    humble(info)  # Humble does not read it
    with pytest.raises(RefusedError, match="ros_distro"):
        jazzy(info)
    # Policies by name in version 8's text: Jazzy parses them, Humble's player does not.
    zero = "{sec: 0, nsec: 0}"
    named = (f"- {{history: keep_last, depth: 1, reliability: reliable, durability: volatile, "
             f"deadline: {zero}, lifespan: {zero}, liveliness: automatic, "
             f"liveliness_lease_duration: {zero}, avoid_ros_namespace_conventions: false}}")
    jazzy_qos_text(named)
    with pytest.raises(RefusedError, match="history"):
        humble_qos(named)


@pytest.mark.parametrize("name", ["rig", "raw", "repaired"])
def test_this_project_and_rosbags_read_the_bags(bags: dict[str, Path], name: str) -> None:
    bag = read_bag(bags[name])  # strict: files, summary, CRCs and metadata.yaml agree
    source = read_bag(bags["rig"])
    n = len(bag.data)
    assert n == len(source.data) if name != "repaired" else 0 < n < len(source.data)
    with Reader(bags[name]) as reader:  # rosbags parses metadata.yaml itself
        assert reader.message_count == n
        for connection in reader.connections:
            spec = SPECS[connection.topic]
            assert connection.msgtype == spec.msgtype
            (qos,) = connection.ext.offered_qos_profiles
            assert qos.history == QosHistory[spec.qos.history.upper()]
            assert qos.reliability == QosReliability[spec.qos.reliability.upper()]
            assert qos.durability == QosDurability[spec.qos.durability.upper()]
            assert qos.depth == spec.qos.depth
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    want = [(bag.topic_names[bag.topic_of[i]], int(bag.time_ns[i]), bag.data[i])
            for i in range(n)]
    assert sorted(got) == sorted(want)
    if name == "repaired":  # a prefix of the recording, per topic
        for topic in bag.topic_names:
            mine = [bag.data[i] for i in bag.indices(topic)]
            assert mine == [source.data[i] for i in source.indices(topic)][: len(mine)]
    assert {s.name for s in TICK_TOPICS} <= set(bag.topic_names)
