"""Reading a rig bag back into arrays: the raw CDR bytes come from `bag_reader` (which
checks the file); when all messages of a topic share the first message's layout they
are decoded at once with `numpy.frombuffer`, otherwise message by message with
`deserialize_cdr`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.serde import SerdeError

from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.cdr_template import (
    NS_PER_S,
    TYPESTORE,
    VALUE_PATHS,
    get_path,
    make_template,
)
from gear_whine_ros.contract.topics import (
    parse_layout_label,
)
from gear_whine_ros.core.errors import InputFileError


def _stamp_ns(sec: np.ndarray, nanosec: np.ndarray) -> np.ndarray:
    return sec.astype(np.int64) * NS_PER_S + nanosec.astype(np.int64)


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


def deserialize(raw: bytes, msgtype: str) -> object:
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
    msgs = [deserialize(r, msgtype) for r in raws]
    out: dict[str, Any] = {}
    if hasattr(msgs[0], "header"):
        stamps = [m.header.stamp for m in msgs]  # type: ignore[attr-defined]
        out["stamp_ns"] = np.array([s.sec * NS_PER_S + s.nanosec for s in stamps], np.int64)
    for path in paths:
        try:
            out[path] = np.array([get_path(m, path) for m in msgs], dtype=np.float64)
        except ValueError:
            raise InputFileError(f"{msgtype}: {path} changes length between messages") from None
    return out


def _decode_topic(msgtype: str, times: list[int], raws: list[bytes]) -> dict[str, Any]:
    out: dict[str, Any] = {"msgtype": msgtype, "time_ns": np.array(times, dtype=np.int64)}
    if msgtype == "std_msgs/msg/String":  # the settings topics (contract.run_config)
        out["texts"] = [deserialize(r, msgtype).data for r in raws]  # type: ignore[attr-defined]
        return out
    paths = VALUE_PATHS.get(msgtype)
    if paths is None or not raws:
        return out  # a type this module does not know: times only
    msg0 = deserialize(raws[0], msgtype)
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
        (M, 4)). std_msgs/String has ``texts`` (the strings); JointState adds ``name``;
        Float64MultiArray adds ``fields`` (from the layout label) and, when the label
        names every column, ``columns`` (field name -> (M,) array). Topics of other
        types, or without messages, have ``msgtype`` and ``time_ns`` only.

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
