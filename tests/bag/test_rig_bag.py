"""Rig bags: round trip through rosbags and through mcap, templates, metadata, errors."""

from __future__ import annotations

import shutil
import struct
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
import yaml
import zstandard
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from gear_whine_ros.bag import mcap_storage
from gear_whine_ros.bag.cdr_template import TYPESTORE, topic_template
from gear_whine_ros.bag.mcap_storage import CHUNK_BYTES
from gear_whine_ros.bag.rig_bag import RigBagWriter
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.bag.tick_batch import TickBatch
from gear_whine_ros.contract.topics import (
    ENCODER,
    FXLMS_WEIGHTS,
    JOINT_NAMES,
    MESH,
    MESH_FIELDS,
    TICK_TOPICS,
    TOPICS_BY_NAME,
    layout_label,
)
from gear_whine_ros.core.errors import InputFileError
from tests.bag.synthetic_ticks import tick_batch

TICKS = 2000
SPLIT = 1300  # written as two batches, so a batch boundary falls inside a chunk
DT_NS = 1_000_000  # 1 ms: the 2,000 ticks span 2 s, so stamps cross whole seconds
WEIGHT_FIELDS = ("w_re_1", "w_im_1", "w_re_2", "w_im_2")
WEIGHT_EVERY = 10

T = get_typestore(Stores.ROS2_HUMBLE).types


def make_batch(start: int, stop: int) -> TickBatch:
    """Ticks start..stop-1 with values unique per tick and per field."""
    i = np.arange(start, stop)
    col = lambda k: i * 1e-3 + k + 0.25 * np.sin(i * (k + 1))  # noqa: E731
    t = i.astype(np.int64) * DT_NS  # simulation time starts at 0
    # Weights every 10th tick, including each batch's last tick, plus pairs at one
    # time (tick 0, the bag's first, among them).
    w_idx = np.sort(np.concatenate([i[i % WEIGHT_EVERY == 9], np.repeat(i[i % 500 == 0], 2)]))
    return tick_batch(col, t,
                      np.column_stack([w_idx * 0.5 + k for k in range(len(WEIGHT_FIELDS))]),
                      w_idx.astype(np.int64) * DT_NS)


FULL = make_batch(0, TICKS)


def expected(topic: str) -> list[object]:
    """The rosbags message objects the bag must hold on `topic`, in order."""
    b = FULL
    stamp = [T["builtin_interfaces/msg/Time"](int(t // 10**9), int(t % 10**9)) for t in b.time_ns]
    hdr = lambda k, frame: T["std_msgs/msg/Header"](stamp[k], frame)  # noqa: E731
    v3 = T["geometry_msgs/msg/Vector3"]
    spec = TOPICS_BY_NAME[topic]
    if topic == ENCODER.name:
        return [
            T[spec.msgtype](
                hdr(k, ""), list(JOINT_NAMES), b.position[k], b.velocity[k], np.zeros(0)
            )
            for k in range(TICKS)
        ]
    if spec.msgtype == "sensor_msgs/msg/Imu":
        acc = b.gear_bearing_accel if "gear" in topic else b.pinion_bearing_accel
        cov = np.zeros(9)
        cov[0] = -1.0
        quat = T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)
        return [
            T[spec.msgtype](
                hdr(k, spec.frame_id),
                quat,
                cov,
                v3(0.0, 0.0, 0.0),
                cov,
                v3(acc[k, 0], acc[k, 1], 0.0),
                np.zeros(9),
            )
            for k in range(TICKS)
        ]
    if spec.msgtype == "geometry_msgs/msg/AccelStamped":
        z = b.gear_angular_accel if "gear" in topic else b.pinion_angular_accel
        accel = T["geometry_msgs/msg/Accel"]
        return [
            T[spec.msgtype](hdr(k, spec.frame_id), accel(v3(0.0, 0.0, 0.0), v3(0.0, 0.0, z[k])))
            for k in range(TICKS)
        ]
    if spec.msgtype == "geometry_msgs/msg/WrenchStamped":
        z = {
            "/drive/steady_torque": b.steady_torque,
            "/drive/torque_ripple": b.torque_ripple,
            "/drive/torque": b.drive_torque,
        }[topic]
        wrench = T["geometry_msgs/msg/Wrench"]
        return [
            T[spec.msgtype](hdr(k, spec.frame_id), wrench(v3(0.0, 0.0, 0.0), v3(0.0, 0.0, z[k])))
            for k in range(TICKS)
        ]
    fields, data = (MESH_FIELDS, b.mesh) if topic == MESH.name else (WEIGHT_FIELDS, b.weights)
    dim = T["std_msgs/msg/MultiArrayDimension"](layout_label(fields), len(fields), len(fields))
    layout = T["std_msgs/msg/MultiArrayLayout"]([dim], 0)
    return [T[spec.msgtype](layout, row) for row in data]


def expected_times(topic: str) -> np.ndarray:
    return FULL.weights_time_ns if topic == FXLMS_WEIGHTS.name else FULL.time_ns


ALL_TOPICS = [s.name for s in TICK_TOPICS] + [FXLMS_WEIGHTS.name]


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bags") / "rig"
    with RigBagWriter(path, weight_fields=WEIGHT_FIELDS) as writer:
        writer.write(make_batch(0, SPLIT))
        writer.write(make_batch(SPLIT, TICKS))
        counts = writer.counts
    assert counts == {t: len(expected_times(t)) for t in ALL_TOPICS}
    return path


def test_rosbags_reads_every_message_as_written(bag: Path) -> None:
    """AnyReader + deserialize_cdr: every field, header.stamp = log time = sim time."""
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in ALL_TOPICS}
        for conn, timestamp, raw in reader.messages():
            got[conn.topic].append((timestamp, raw))
        msgtypes = {c.topic: c.msgtype for c in reader.connections}
    assert set(got) == set(ALL_TOPICS)
    for topic, messages in got.items():
        assert msgtypes[topic] == TOPICS_BY_NAME[topic].msgtype
        times = np.array([t for t, _ in messages])
        np.testing.assert_array_equal(times, expected_times(topic), err_msg=topic)
        for (timestamp, raw), want in zip(messages, expected(topic), strict=True):
            # Byte equality with rosbags' serializer covers every field, frame and label.
            assert raw == bytes(TYPESTORE.serialize_cdr(want, msgtypes[topic])), topic
            msg = TYPESTORE.deserialize_cdr(raw, msgtypes[topic])
            if hasattr(msg, "header"):
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == timestamp
    last = TYPESTORE.deserialize_cdr(got[MESH.name][-1][1], MESH.msgtype)
    np.testing.assert_array_equal(last.data, FULL.mesh[-1])
    assert last.layout.dim[0].label.split(",") == list(MESH_FIELDS)


@pytest.mark.slow
def test_mcap_reads_every_message_as_written(bag: Path) -> None:
    """mcap + mcap_ros2 decoder: ros2 profile, ros2msg schemas, cdr, times, sequence."""
    with (bag / "rig.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            spec = TOPICS_BY_NAME[channel.topic]
            # rmw's numbers (rosbag2 metadata version 8, what Humble parses)
            assert qos[0]["reliability"] == QosReliability[spec.qos.reliability.upper()].value
            assert qos[0]["depth"] == spec.qos.depth
        decoded: dict[str, list[tuple[int, int, int, object]]] = {t: [] for t in ALL_TOPICS}
        for _, channel, message, msg in reader.iter_decoded_messages():
            decoded[channel.topic].append(
                (message.log_time, message.publish_time, message.sequence, msg)
            )
    for topic, rows in decoded.items():
        times = expected_times(topic)
        np.testing.assert_array_equal([r[0] for r in rows], times, err_msg=topic)
        np.testing.assert_array_equal([r[1] for r in rows], times, err_msg=topic)
        assert [r[2] for r in rows] == list(range(1, len(times) + 1)), topic
        for (_, _, _, got), want in zip(rows, expected(topic), strict=True):
            assert_same_message(got, want, topic)


def assert_same_message(got: object, want: object, where: str) -> None:
    """Compare an mcap_ros2 decoded message with a rosbags message, field by field."""
    for name in (f for f in vars(want) if not f.startswith("__")):
        g, w = getattr(got, name), getattr(want, name)
        if isinstance(w, np.ndarray):
            np.testing.assert_array_equal(np.asarray(g, dtype=float), w, err_msg=where)
        elif isinstance(w, list):
            assert len(g) == len(w), where
            for gi, wi in zip(g, w, strict=True):
                if isinstance(wi, str):
                    assert gi == wi, where
                else:
                    assert_same_message(gi, wi, f"{where}.{name}")
        elif hasattr(w, "__msgtype__"):
            assert_same_message(g, w, f"{where}.{name}")
        else:
            assert g == w, f"{where}.{name}: {g!r} != {w!r}"


def test_metadata_yaml_counts_and_storage(bag: Path) -> None:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 8  # what Humble, Jazzy and Kilted all read: test_bag_metadata
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["rig.mcap"]
    assert meta["compression_mode"] == ""  # chunk compression lives inside the MCAP file
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0
    assert meta["duration"]["nanoseconds"] == (TICKS - 1) * DT_NS
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts == {t: len(expected_times(t)) for t in ALL_TOPICS}
    assert meta["message_count"] == sum(counts.values())
    for entry in meta["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        spec = TOPICS_BY_NAME[topic["name"]]
        assert topic["type"] == spec.msgtype
        assert topic["serialization_format"] == "cdr"
        profiles = yaml.safe_load(topic["offered_qos_profiles"])  # a YAML text in version 8
        assert profiles[0]["history"] == QosHistory[spec.qos.history.upper()].value
        assert profiles[0]["durability"] == QosDurability[spec.qos.durability.upper()].value


def test_chunks_are_zstd_and_in_time_order(bag: Path) -> None:
    """Chunk compression (what Foxglove reads), not a file-compressed .mcap.zstd."""
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "rig.mcap"]
    data = (bag / "rig.mcap").read_bytes()
    assert data[:8] == data[-8:] == b"\x89MCAP0\r\n"
    with (bag / "rig.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = summary.chunk_indexes
    assert len(chunks) >= 3
    assert {c.compression for c in chunks} == {"zstd"}
    assert all(c.compressed_size < c.uncompressed_size for c in chunks)
    assert max(c.uncompressed_size for c in chunks) < 2 * CHUNK_BYTES
    assert summary.statistics.message_count == sum(len(expected_times(t)) for t in ALL_TOPICS)
    # Streamed in file order, the log times never go back (players and plots like that).
    with (bag / "rig.mcap").open("rb") as f:
        times = [m.log_time for _, _, m in NonSeekingReader(f).iter_messages()]
    assert np.all(np.diff(times) >= 0)


def test_message_indexes_point_at_their_messages(bag: Path) -> None:
    """Chunk and message indexes (written by numpy here) lead to the right records."""
    raw = (bag / "rig.mcap").read_bytes()
    with (bag / "rig.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    indexed = 0
    for chunk in summary.chunk_indexes:
        opcode, _ = struct.unpack_from("<BQ", raw, chunk.chunk_start_offset)
        assert opcode == 0x06
        pos = chunk.chunk_start_offset + 9 + 28  # times, sizes and CRC
        (n,) = struct.unpack_from("<I", raw, pos)
        assert raw[pos + 4 : pos + 4 + n] == b"zstd"
        (size,) = struct.unpack_from("<Q", raw, pos + 4 + n)
        start = pos + 12 + n
        records = zstandard.ZstdDecompressor().decompress(
            raw[start : start + size], max_output_size=chunk.uncompressed_size
        )
        for cid, offset in chunk.message_index_offsets.items():
            opcode, _, channel, length = struct.unpack_from("<BQHI", raw, offset)
            assert (opcode, channel) == (0x07, cid)
            entries = np.frombuffer(raw, "<u8", length // 8, offset + 15).reshape(-1, 2)
            for log_time, at in entries:
                op, _, ch, _, t_log = struct.unpack_from("<BQHIQ", records, int(at))
                assert (op, ch, t_log) == (0x05, cid, log_time)
            indexed += len(entries)
    assert indexed == summary.statistics.message_count


def test_read_rig_bag_returns_named_columns(bag: Path) -> None:
    data = read_rig_bag(bag)
    assert set(data) == set(ALL_TOPICS)
    enc = data[ENCODER.name]
    assert enc["name"] == JOINT_NAMES
    np.testing.assert_array_equal(enc["position"], FULL.position)
    np.testing.assert_array_equal(enc["velocity"], FULL.velocity)
    assert enc["effort"].shape == (TICKS, 0)
    for topic in ALL_TOPICS:
        np.testing.assert_array_equal(data[topic]["time_ns"], expected_times(topic))
        if "stamp_ns" in data[topic]:
            np.testing.assert_array_equal(data[topic]["stamp_ns"], expected_times(topic))
    imu = data["/rig/gear_bearing/imu"]
    np.testing.assert_array_equal(imu["linear_acceleration.x"], FULL.gear_bearing_accel[:, 0])
    np.testing.assert_array_equal(imu["linear_acceleration.y"], FULL.gear_bearing_accel[:, 1])
    np.testing.assert_array_equal(
        data["/rig/pinion_bearing/imu"]["linear_acceleration.y"], FULL.pinion_bearing_accel[:, 1]
    )
    np.testing.assert_array_equal(
        data["/rig/pinion/angular_acceleration"]["accel.angular.z"], FULL.pinion_angular_accel
    )
    np.testing.assert_array_equal(data["/drive/torque"]["wrench.torque.z"], FULL.drive_torque)
    mesh = data[MESH.name]
    assert mesh["fields"] == MESH_FIELDS
    for k, name in enumerate(MESH_FIELDS):
        np.testing.assert_array_equal(mesh["columns"][name], FULL.mesh[:, k])
    weights = data[FXLMS_WEIGHTS.name]
    assert weights["fields"] == WEIGHT_FIELDS
    np.testing.assert_array_equal(weights["data"], FULL.weights)


def test_read_rig_bag_falls_back_for_varying_layouts(tmp_path: Path) -> None:
    """Messages whose layout changes (frame ids of different length) still decode."""
    path = tmp_path / "foreign"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        msgtype = "geometry_msgs/msg/WrenchStamped"
        conn = writer.add_connection("/drive/torque", msgtype, typestore=TYPESTORE)
        v3, wrench = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Wrench"]
        for k, frame in enumerate(["a", "drive_shaft", ""]):
            stamp = T["builtin_interfaces/msg/Time"](k, 7)
            msg = T[msgtype](
                T["std_msgs/msg/Header"](stamp, frame), wrench(v3(1.0, 2.0, 3.0), v3(0, 0, k + 0.5))
            )
            writer.write(conn, k * 10**9 + 7, TYPESTORE.serialize_cdr(msg, msgtype))
    got = read_rig_bag(path)["/drive/torque"]
    np.testing.assert_array_equal(got["wrench.torque.z"], [0.5, 1.5, 2.5])
    np.testing.assert_array_equal(got["wrench.force.y"], [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(got["stamp_ns"], got["time_ns"])


@pytest.mark.parametrize("spec", [*TICK_TOPICS, FXLMS_WEIGHTS], ids=lambda s: s.name)
def test_templates_equal_rosbags_serialize_cdr(spec: object) -> None:
    """A filled template is byte for byte what rosbags serializes for the same message."""
    fields = WEIGHT_FIELDS if spec is FXLMS_WEIGHTS else MESH_FIELDS
    template = topic_template(spec, fields)
    rng = np.random.default_rng(7)
    times = np.array([0, 999_999_999, 1_000_000_000, 12_345_678_901_234], dtype=np.int64)
    values = {  # every value field (an empty sequence such as effort has none to fill)
        path: rng.normal(size=(len(times), *shape))
        for path, (_, shape) in template.fields.items()
        if shape != (0,)
    }
    rows = template.fill(times, values)
    for k, t in enumerate(times):
        msg = TYPESTORE.deserialize_cdr(template.data, spec.msgtype)
        if template.stamp_offset is not None:
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(t // 10**9), int(t % 10**9)
        for path, v in values.items():
            *parents, last = path.split(".")
            obj = msg
            for p in parents:
                obj = getattr(obj, p)
            setattr(obj, last, v[k] if v[k].ndim else float(v[k]))
        assert rows[k].tobytes() == bytes(TYPESTORE.serialize_cdr(msg, spec.msgtype))


def test_types_are_identical_in_humble_jazzy_kilted() -> None:
    """Why one typestore serves bags of all three distributions."""
    stores = [get_typestore(s) for s in (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY, Stores.ROS2_KILTED)]
    for msgtype in {s.msgtype for s in TOPICS_BY_NAME.values()}:
        assert len({s.generate_msgdef(msgtype, ros_version=2)[0] for s in stores}) == 1
        assert len({s.hash_rihs01(msgtype) for s in stores}) == 1


def test_exception_inside_with_keeps_what_was_written(tmp_path: Path) -> None:
    path = tmp_path / "crashed"
    with pytest.raises(RuntimeError, match="simulation blew up"), RigBagWriter(path) as writer:
        writer.write(TickBatch(**_kwargs(300)))
        raise RuntimeError("simulation blew up")
    data = read_rig_bag(path)
    assert {len(v["time_ns"]) for v in data.values()} == {300}
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 300 * len(TICK_TOPICS)


def test_empty_bag_is_valid(tmp_path: Path) -> None:
    with RigBagWriter(tmp_path / "empty") as writer:
        writer.write(TickBatch(**_kwargs(0)))
    assert all(len(v["time_ns"]) == 0 for v in read_rig_bag(tmp_path / "empty").values())
    with (tmp_path / "empty" / "empty.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    stats = summary.statistics
    assert (stats.message_count, stats.message_start_time, stats.message_end_time) == (0, 0, 0)
    assert all(c.message_start_time == c.message_end_time == 0 for c in summary.chunk_indexes)


def test_refuses_existing_path_and_missing_parent(tmp_path: Path) -> None:
    (tmp_path / "taken").mkdir()
    with pytest.raises(InputFileError, match=r"exists already.*taken"):
        RigBagWriter(tmp_path / "taken")
    with pytest.raises(InputFileError, match=r"parent directory.*no_such_dir"):
        RigBagWriter(tmp_path / "no_such_dir" / "bag")
    assert not (tmp_path / "no_such_dir").exists()


def _kwargs(n: int = 5) -> dict[str, np.ndarray]:
    batch = make_batch(0, n)
    return {k: v for k, v in vars(batch).items() if not k.startswith("weights")}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"position": np.zeros((5, 3))}, r"position: need shape \(5, 4\), got \(5, 3\)"),
        ({"drive_torque": np.zeros((5, 1))}, r"drive_torque: need shape \(5\), got \(5, 1\)"),
        ({"mesh": np.zeros(5)}, r"mesh: need shape \(5, N\)"),
        ({"time_ns": np.arange(5) * 1e-4}, "time_ns: need integer nanoseconds"),
        ({"time_ns": np.array([0, 2, 1, 3, 4])}, "time_ns: times must not decrease"),
        ({"time_ns": np.arange(-1, 4)}, r"time_ns: times must lie in \[0,"),
        ({"velocity": np.full((5, 4), "x")}, "velocity: need real numbers"),
        ({"weights": np.zeros((1, 4))}, "give weights and weights_time_ns together"),
        ({"weights": np.zeros((1, 4)), "weights_time_ns": np.array([10**12])}, "within the batch"),
    ],
)
def test_batch_rejects_bad_arrays(change: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TickBatch(**{**_kwargs(), **change})


def test_writer_rejects_batches_that_do_not_fit(tmp_path: Path) -> None:
    with RigBagWriter(tmp_path / "bag", mesh_fields=("a", "b")) as writer:
        with pytest.raises(ValueError, match=rf"mesh: need 2 columns \(mesh_fields\), got "
                                             rf"{len(MESH_FIELDS)}"):
            writer.write(TickBatch(**_kwargs()))
        good = TickBatch(**{**_kwargs(), "mesh": np.zeros((5, 2))})
        with pytest.raises(ValueError, match="has no weight_fields"):
            extra = {"weights": np.zeros((1, 3)), "weights_time_ns": np.array([0])}
            writer.write(TickBatch(**vars(good) | extra))
        writer.write(good)
        with pytest.raises(ValueError, match="before the last tick written"):
            writer.write(good)
        assert writer.counts[ENCODER.name] == 5
    with pytest.raises(ValueError, match="is closed"):
        writer.write(good)


def test_read_rig_bag_reports_missing_and_corrupt_bags(bag: Path, tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match=r"bag not found: .*nothing_here"):
        read_rig_bag(tmp_path / "nothing_here")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text((bag / "metadata.yaml").read_text())
    (broken / "rig.mcap").write_bytes((bag / "rig.mcap").read_bytes()[:5000])
    with pytest.raises(InputFileError, match=r"cannot read bag .*broken") as err:
        read_rig_bag(broken)
    assert "\n" not in str(err.value)
    (broken / "metadata.yaml").write_text("not: [a, bag")
    with pytest.raises(InputFileError, match="not a readable rosbag2 metadata file"):
        read_rig_bag(broken)


def test_rosbags_is_the_version_the_fast_writer_was_validated_with() -> None:
    # The bulk MCAP path subclasses rosbags' internal MCAP storage (rosbag2.storage_mcap):
    # an upgrade must be re-validated by this file's round trips before the pin moves.
    assert version("rosbags") == "0.11.9"


def test_a_bag_is_not_started_on_a_nearly_full_disk(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Below MIN_FREE_BYTES free the writer refuses with the figures, and leaves no
    directory behind. The free space is what shutil reports; a real nearly full disk is
    not something a test can make on any machine, so the report is set."""
    free = mcap_storage.MIN_FREE_BYTES - 1

    def nearly_full(path):
        return shutil._ntuple_diskusage(10 * mcap_storage.MIN_FREE_BYTES, 0, free)

    monkeypatch.setattr(mcap_storage.shutil, "disk_usage", nearly_full)
    out = tmp_path / "bag"
    with pytest.raises(InputFileError, match=r"only 15 MiB free there, 16 MiB needed"):
        RigBagWriter(out)
    assert not out.exists()
    monkeypatch.setattr(mcap_storage.shutil, "disk_usage",
                        lambda path: shutil._ntuple_diskusage(0, 0, mcap_storage.MIN_FREE_BYTES))
    RigBagWriter(out).close()  # exactly the minimum is enough
    assert (out / "metadata.yaml").is_file()
