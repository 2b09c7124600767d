"""ROS messages of the rig: byte for byte the offline bags' messages; defensive reading."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from gear_whine_ros.bag.cdr_template import TYPESTORE, topic_template
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    MESH_FIELDS,
    STEADY_TORQUE,
    TOPICS_BY_NAME,
)
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.ros import messages

TIME_NS = 1_234_500_000


@pytest.fixture(scope="module")
def row() -> np.ndarray:
    plant = Plant(RigParameters())
    return plant.run(np.full(20, plant.static_drive_torque))[-1]


def _template_bytes(topic: str, values: dict[str, np.ndarray], fields=()) -> bytes:
    template = topic_template(TOPICS_BY_NAME[topic], fields)
    batch = {k: np.atleast_1d(np.asarray(v, dtype=float))[None, ...] for k, v in values.items()}
    return template.fill(np.array([TIME_NS]), batch)[0].tobytes()


def _same(ros_bytes: bytes, bag_bytes: bytes, msgtype: str) -> None:
    """The same decoded message: rclpy leaves CDR padding uninitialised and may pad the
    end to 8 bytes, so bytes may differ where no field is; every field must not."""
    assert 0 <= len(ros_bytes) - len(bag_bytes) < 8
    a = TYPESTORE.deserialize_cdr(ros_bytes[: len(bag_bytes)], msgtype)  # trailing padding
    b = TYPESTORE.deserialize_cdr(bag_bytes, msgtype)
    assert _fields(a) == _fields(b)


def _fields(msg: object) -> object:
    if hasattr(msg, "__dataclass_fields__"):
        return {k: _fields(getattr(msg, k)) for k in msg.__dataclass_fields__}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, list):
        return [_fields(v) for v in msg]
    return msg


def test_sensor_messages_serialize_like_the_bag_templates(row: np.ndarray) -> None:
    msgs = messages.sensor_messages(row, TIME_NS)
    expected = {
        "/rig/encoder": {"position": row[kn.O_POS : kn.O_POS + 4],
                         "velocity": row[kn.O_VEL : kn.O_VEL + 4]},
        "/rig/gear_bearing/imu": {"linear_acceleration.x": row[kn.O_ACC],
                                  "linear_acceleration.y": row[kn.O_ACC + 1]},
        "/rig/pinion_bearing/imu": {"linear_acceleration.x": row[kn.O_ACC + 2],
                                    "linear_acceleration.y": row[kn.O_ACC + 3]},
        "/rig/gear/angular_acceleration": {"accel.angular.z": row[kn.O_ALPHA + 1]},
        "/rig/pinion/angular_acceleration": {"accel.angular.z": row[kn.O_ALPHA + 2]},
    }
    for topic, values in expected.items():
        _same(serialize_message(msgs[topic]), _template_bytes(topic, values),
              TOPICS_BY_NAME[topic].msgtype)
    mesh = _template_bytes("/rig/mesh", {"data": row[kn.O_MESH : kn.N_OUT]}, MESH_FIELDS)
    _same(serialize_message(msgs["/rig/mesh"]), mesh, "std_msgs/msg/Float64MultiArray")


def test_torque_messages_serialize_like_the_bag_templates() -> None:
    for topic in (STEADY_TORQUE.name, DRIVE_TORQUE.name):
        msg = messages.torque(TIME_NS, 29.25, topic)
        _same(serialize_message(msg), _template_bytes(topic, {"wrench.torque.z": 29.25}),
              "geometry_msgs/msg/WrenchStamped")
        assert messages.stamp_ns(msg.header.stamp) == TIME_NS


def test_unusable_commands_are_refused() -> None:
    assert messages.read_torque(messages.torque(0, 1.5)) == 1.5
    for bad in (math.nan, math.inf, -math.inf):
        assert messages.read_torque(messages.torque(0, bad)) is None


def test_labelled_arrays_round_trip_and_malformed_layouts_are_refused() -> None:
    msg = messages.labelled_array(("a", "b"), np.array([1.0, 2.0]))
    assert messages.read_labelled(msg) == {"a": 1.0, "b": 2.0}
    short = messages.labelled_array(("a", "b"), np.array([1.0, 2.0]))
    short.data = [1.0]
    assert messages.read_labelled(short) is None
    bare = Float64MultiArray(data=[1.0])
    assert messages.read_labelled(bare) is None
    two = Float64MultiArray(data=[1.0], layout=bare.layout)
    two.layout.dim = [MultiArrayDimension(label="a", size=1, stride=1)] * 2
    assert messages.read_labelled(two) is None


def test_a_bag_of_rclpy_serialized_messages_reads_back(tmp_path, row: np.ndarray) -> None:
    # What a raw recorder of the node graph stores: rclpy's bytes, padding and all.
    bag = tmp_path / "bag"
    msgs = messages.sensor_messages(row, TIME_NS)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/rig/encoder", "sensor_msgs/msg/JointState",
                                     typestore=TYPESTORE)
        for k in range(3):
            msgs["/rig/encoder"].header.stamp = messages.stamp(TIME_NS + k)
            writer.write(conn, TIME_NS + k, serialize_message(msgs["/rig/encoder"]))
    data = read_rig_bag(bag)["/rig/encoder"]
    np.testing.assert_array_equal(data["position"], np.tile(row[kn.O_POS : kn.O_POS + 4], (3, 1)))
    assert data["stamp_ns"].tolist() == [TIME_NS, TIME_NS + 1, TIME_NS + 2]
