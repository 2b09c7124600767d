"""Block messages as CDR bytes: the same bytes as rosbags' serializer for every row count,
read back by rclpy, other publishers' serializations read, anything else refused."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.rig.transport import (
    COEFFICIENT_COLUMNS,
    ORDER_ROWS,
    RECORD_COLUMNS,
    SAMPLE_ROWS,
    SENSOR_COLUMNS,
)
from gear_whine_ros.ros.block_wire import MAX_CACHED, BlockWire

LAYOUTS = [(SAMPLE_ROWS, SENSOR_COLUMNS), (SAMPLE_ROWS, RECORD_COLUMNS),
           (ORDER_ROWS, COEFFICIENT_COLUMNS)]


@pytest.mark.parametrize("kind, columns", LAYOUTS)
@pytest.mark.parametrize("n", [1, 2, 3, 20, 100, 4321])
def test_encoding_is_the_serializers_for_every_row_count(kind, columns, n: int) -> None:
    wire = BlockWire(kind, columns)
    rows = np.random.default_rng(n).normal(size=(n, len(columns)))
    data = wire.encode(rows)
    msg = wire.message(rows)
    rosbags = TYPESTORE.types["std_msgs/msg/Float64MultiArray"]
    dims = [TYPESTORE.types["std_msgs/msg/MultiArrayDimension"](d.label, d.size, d.stride)
            for d in msg.layout.dim]
    expected = TYPESTORE.serialize_cdr(rosbags(TYPESTORE.types[
        "std_msgs/msg/MultiArrayLayout"](dims, 0), rows.ravel()),
        "std_msgs/msg/Float64MultiArray")
    assert data == bytes(expected)
    back = deserialize_message(data, Float64MultiArray)
    assert [d.size for d in back.layout.dim] == [n, len(columns)]
    np.testing.assert_array_equal(np.asarray(back.data).reshape(n, -1), rows)
    np.testing.assert_array_equal(wire.decode(data), rows)


def test_other_serializations_are_read_and_other_layouts_refused() -> None:
    wire = BlockWire(SAMPLE_ROWS, SENSOR_COLUMNS)
    rows = np.arange(3.0 * len(SENSOR_COLUMNS)).reshape(3, -1)
    np.testing.assert_array_equal(wire.decode(serialize_message(wire.message(rows))), rows)
    other = BlockWire(SAMPLE_ROWS, RECORD_COLUMNS).encode(np.zeros((3, len(RECORD_COLUMNS))))
    assert wire.decode(other) is None  # other columns
    assert wire.decode(wire.encode(rows)[:-8]) is None  # truncated
    assert wire.decode(b"\x00\x01\x00\x00garbage") is None


def test_varying_row_counts_keep_a_bounded_cache() -> None:
    wire = BlockWire(SAMPLE_ROWS, SENSOR_COLUMNS)
    for n in range(1, 200):
        rows = np.full((n, len(SENSOR_COLUMNS)), float(n))
        np.testing.assert_array_equal(wire.decode(wire.encode(rows)), rows)
    assert len(wire._prefixes) <= MAX_CACHED
