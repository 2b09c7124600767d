"""The offline runner's bag: every topic and field, read back by rosbags and by mcap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.topics import JOINT_NAMES, MESH_FIELDS, TICK_TOPICS
from gear_whine_ros.offline.simulate import SimulationResult, simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import MESH

TICKS = 500


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimulationResult, Path]:
    bag = tmp_path_factory.mktemp("sim") / "bag"
    result = simulate(RigParameters(), TICKS / 10_000.0, out=bag, progress=False)
    return result, bag


def _expected(result: SimulationResult) -> dict[str, dict[str, np.ndarray]]:
    r = result.rows
    return {
        "/rig/encoder": {"position": r[:, kn.O_POS : kn.O_POS + 4],
                         "velocity": r[:, kn.O_VEL : kn.O_VEL + 4]},
        "/rig/gear_bearing/imu": {"linear_acceleration.x": r[:, kn.O_ACC],
                                  "linear_acceleration.y": r[:, kn.O_ACC + 1]},
        "/rig/pinion_bearing/imu": {"linear_acceleration.x": r[:, kn.O_ACC + 2],
                                    "linear_acceleration.y": r[:, kn.O_ACC + 3]},
        "/rig/gear/angular_acceleration": {"accel.angular.z": r[:, kn.O_ALPHA + 1]},
        "/rig/pinion/angular_acceleration": {"accel.angular.z": r[:, kn.O_ALPHA + 2]},
        "/drive/steady_torque": {"wrench.torque.z": result.steady_torque},
        "/drive/torque_ripple": {"wrench.torque.z": result.torque_ripple},
        "/drive/torque": {"wrench.torque.z": result.steady_torque + result.torque_ripple},
        "/rig/mesh": {"data": r[:, MESH]},
    }


def _get(msg: object, path: str) -> object:
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


def test_counts_equal_ticks(recorded: tuple[SimulationResult, Path]) -> None:
    result, bag = recorded
    counts = dict(result.counts)
    assert counts.pop("/rig/config") == 1  # the run's settings, once
    assert set(counts) == {t.name for t in TICK_TOPICS}
    assert all(count == TICKS for count in counts.values())
    assert (bag / "metadata.yaml").is_file()


def test_rosbags_reads_every_topic_and_field(recorded: tuple[SimulationResult, Path]) -> None:
    result, bag = recorded
    expected = _expected(result)
    stamps_ns = np.round(result.time * 1e9).astype(np.int64)
    seen: dict[str, list] = {topic: [] for topic in expected}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        for conn, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/rig/config":  # the run's settings: JSON, once
                assert json.loads(msg.data)["teeth_gear"] == 70
                continue
            seen[conn.topic].append((timestamp, msg))
    for topic, fields in expected.items():
        msgs = seen[topic]
        assert len(msgs) == TICKS, topic
        assert [t for t, _ in msgs] == stamps_ns.tolist(), topic
        for path, values in fields.items():
            got = np.array([np.asarray(_get(m, path), dtype=float) for _, m in msgs])
            np.testing.assert_array_equal(got, values, err_msg=f"{topic} {path}")
        first = msgs[0][1]
        if hasattr(first, "header"):
            stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs]
            assert stamps == stamps_ns.tolist(), topic
    encoder = seen["/rig/encoder"][0][1]
    assert list(encoder.name) == list(JOINT_NAMES)
    imu = seen["/rig/gear_bearing/imu"][0][1]
    assert imu.orientation_covariance[0] == -1.0
    mesh = seen["/rig/mesh"][0][1]
    assert mesh.layout.dim[0].label == ",".join(MESH_FIELDS)
    assert mesh.layout.dim[0].size == len(MESH_FIELDS)


def test_mcap_ros2_decodes_every_message(recorded: tuple[SimulationResult, Path]) -> None:
    result, bag = recorded
    expected = _expected(result)
    (mcap_file,) = bag.glob("*.mcap")
    counts: dict[str, int] = dict.fromkeys(expected, 0)
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/rig/config":
                assert json.loads(decoded.data)["sensor_rate"] == 10000.0
                continue
            k = counts[channel.topic]
            for path, values in expected[channel.topic].items():
                np.testing.assert_array_equal(np.asarray(_get(decoded, path), dtype=float),
                                              values[k], err_msg=f"{channel.topic} {path}")
            assert message.log_time == round(result.time[k] * 1e9)
            counts[channel.topic] = k + 1
    assert all(c == TICKS for c in counts.values()), counts


def test_project_reader_round_trip(recorded: tuple[SimulationResult, Path]) -> None:
    result, bag = recorded
    data = read_rig_bag(bag)
    np.testing.assert_array_equal(data["/rig/encoder"]["position"],
                                  result.rows[:, kn.O_POS : kn.O_POS + 4])
    mesh = data["/rig/mesh"]
    assert tuple(mesh["fields"]) == MESH_FIELDS
    np.testing.assert_array_equal(mesh["columns"]["normal_force"],
                                  result.mesh("normal_force"))
