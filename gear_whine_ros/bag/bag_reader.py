"""Opening a bag as users hand it over: a rosbag2 directory, or one bare .mcap file.

A rosbag2 directory names its files in `metadata.yaml` (`ros2 bag record` and this
project's writers both write it); its per-topic counts are checked against the
files, so a damaged or edited `metadata.yaml` is found. Messages of all files come
in log-time order (stable: equal times keep their file order), like `ros2 bag play`.
Only MCAP storage is read; a sqlite3 bag is refused with a sentence saying so.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from gear_whine_ros.bag.mcap_reader import McapFile, read_mcap
from gear_whine_ros.core.errors import InputFileError

METADATA = "metadata.yaml"
# libyaml's loader where PyYAML has it: the pure-Python one takes ~70 ms for a rig bag's
# metadata.yaml, longer than reading the file it describes.
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    message_encoding: str  # cdr
    offered_qos: str  # the rosbag2 `offered_qos_profiles` YAML text, "" if none
    count: int

    def qos_profiles(self) -> list[dict]:
        """The recorded publishers' QoS profiles (mappings); [] if none or unreadable."""
        try:
            profiles = yaml.load(self.offered_qos, Loader=YAML_LOADER) if self.offered_qos else []
        except yaml.YAMLError:
            return []
        return [p for p in profiles if isinstance(p, dict)] if isinstance(profiles, list) else []


@dataclass
class Bag:
    """All messages of a bag, in log-time order.

    ``topic_of[i]``, ``time_ns[i]``, ``data[i]``: the i-th message's topic index (into
    ``topic_names``), log time [ns] and serialized bytes.
    """

    path: Path
    files: list[McapFile]
    metadata: dict | None
    topics: dict[str, TopicInfo]
    topic_names: list[str]
    topic_of: np.ndarray
    time_ns: np.ndarray
    data: list[bytes] = field(repr=False)

    @property
    def finished(self) -> bool:
        # A bare .mcap file has no metadata.yaml to miss; a rosbag2 directory needs it.
        return all(f.finished for f in self.files) and (
            self.metadata is not None or self.path.is_file())

    @property
    def problems(self) -> list[str]:
        return [f"{f.path.name}: {f.problem}" for f in self.files if f.problem]

    def indices(self, topic: str) -> np.ndarray:
        """Positions (in time order) of the messages of `topic`."""
        return np.flatnonzero(self.topic_of == self.topic_names.index(topic))


def natural_order(path: Path) -> list:
    """Sort key: bag_2.mcap before bag_10.mcap (rosbag2 numbers its split files)."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def _load_metadata(path: Path) -> dict:
    try:
        info = yaml.load(path.read_text(encoding="utf-8"), Loader=YAML_LOADER)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        reason = " ".join(str(exc).split())
        raise InputFileError(f"{path}: not a readable rosbag2 metadata file ({reason})") from None
    info = info.get("rosbag2_bagfile_information") if isinstance(info, dict) else None
    files = info.get("relative_file_paths") if isinstance(info, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise InputFileError(f"{path}: not a rosbag2 metadata file (no relative_file_paths)")
    storage = info.get("storage_identifier")
    if storage != "mcap":
        raise InputFileError(f"{path}: storage {storage!r} is not supported, only mcap "
                             "(convert with `ros2 bag convert`)")
    return info


def bag_files(path: Path, strict: bool = True) -> tuple[list[Path], dict | None]:
    """The MCAP files of a bag path and its metadata (None for a bare file or salvage)."""
    if not path.exists():
        raise InputFileError(f"bag not found: {path}")
    if path.is_file():
        return [path], None
    meta = path / METADATA
    if not meta.exists():
        if strict:
            raise InputFileError(
                f"{path}: no {METADATA}: not a rosbag2 bag, or its recorder did not finish "
                f"(`gear-whine bag repair {path}` rebuilds it)")
        files = sorted(path.glob("*.mcap"), key=natural_order)
        if not files:
            raise InputFileError(f"{path}: no {METADATA} and no .mcap file: not a bag")
        return files, None
    info = _load_metadata(meta)
    files = [path / name for name in info["relative_file_paths"]]
    for f in files:
        if not f.is_file() or f.resolve().parent != path.resolve():
            raise InputFileError(f"{meta}: names {f.name}, which is not a file of the bag")
    return files, info


def _check_metadata(path: Path, info: dict, topics: dict[str, TopicInfo], total: int) -> None:
    """metadata.yaml must describe the files: counts and types per topic, the total."""
    where = path / METADATA
    listed = info.get("topics_with_message_count")
    if not isinstance(listed, list):
        raise InputFileError(f"{where}: no topics_with_message_count list")
    for entry in listed:
        try:
            meta = entry["topic_metadata"]
            name, msgtype, count = meta["name"], meta["type"], int(entry["message_count"])
        except (TypeError, KeyError, ValueError):
            raise InputFileError(f"{where}: malformed topics_with_message_count") from None
        held = topics[name].count if name in topics else 0
        if held != count:
            raise InputFileError(f"{where} lists {count} messages on {name}, the bag holds "
                                 f"{held}")
        if name in topics and msgtype != topics[name].msgtype:
            raise InputFileError(f"{where} lists {name} as {msgtype}, the bag holds "
                                 f"{topics[name].msgtype}")
    if info.get("message_count", total) != total:
        raise InputFileError(f"{where} lists {info.get('message_count')} messages, the bag "
                             f"holds {total}")


def read_bag(path: str | Path, strict: bool = True) -> Bag:
    """Every message of a bag; `strict` as in mcap_reader (False: salvage what is there).

    Raises
    ------
    InputFileError
        The bag is missing, not a bag, damaged or (strict) unfinished.
    """
    path = Path(path)
    paths, info = bag_files(path, strict)
    return combine(path, [read_mcap(p, strict) for p in paths], info, strict)


def combine(path: Path, files: list[McapFile], info: dict | None, strict: bool = True) -> Bag:
    """One Bag of the files' messages (in log-time order); `info`: their metadata.yaml."""
    topics: dict[str, TopicInfo] = {}
    names: list[str] = []
    topic_parts, times, data = [], [], []
    for f in files:
        index_of = {}
        for cid, channel in f.channels.items():
            msgtype = f.msgtype(cid)
            known = topics.get(channel.topic)
            if known is not None and known.msgtype != msgtype:
                raise InputFileError(f"{path}: topic {channel.topic} has two types, "
                                     f"{known.msgtype} and {msgtype}")
            if known is None:
                names.append(channel.topic)
                topics[channel.topic] = TopicInfo(
                    channel.topic, msgtype, channel.message_encoding,
                    channel.metadata.get("offered_qos_profiles", ""), 0)
            index_of[cid] = names.index(channel.topic)
        lookup = np.zeros(max(index_of, default=0) + 1, dtype=np.int32)
        for cid, i in index_of.items():
            lookup[cid] = i
        topic_parts.append(lookup[np.asarray(f.channel_ids, dtype=np.int64)])
        times.append(np.asarray(f.log_times, dtype=np.int64))
        data += f.data
    topic_of = np.concatenate(topic_parts) if topic_parts else np.zeros(0, np.int32)
    time_ns = np.concatenate(times) if times else np.zeros(0, np.int64)
    counts = np.bincount(topic_of, minlength=len(names))
    for i, name in enumerate(names):
        t = topics[name]
        topics[name] = TopicInfo(t.name, t.msgtype, t.message_encoding, t.offered_qos,
                                 int(counts[i]))
    if strict and info is not None:
        _check_metadata(path, info, topics, len(time_ns))
    order = np.argsort(time_ns, kind="stable")
    if np.any(order != np.arange(len(order))):
        topic_of, time_ns = topic_of[order], time_ns[order]
        data = [data[i] for i in order]
    return Bag(path, files, info, topics, names, topic_of, time_ns, data)
