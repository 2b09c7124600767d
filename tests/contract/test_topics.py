"""The topic catalogue: complete, consistent, and renderable for the README."""

from __future__ import annotations

import pytest
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.typesys import Stores, get_typestore

from gear_whine_ros.contract.topics import (
    FXLMS_WEIGHTS,
    JOINT_NAMES,
    MESH_FIELD_DESCRIPTIONS,
    MESH_FIELD_UNITS,
    MESH_FIELDS,
    TICK_TOPICS,
    TOPICS,
    TOPICS_BY_NAME,
    layout_label,
    mesh_fields_markdown_table,
    parse_layout_label,
    topics_markdown_table,
)
from gear_whine_ros.core.errors import ParameterError


def test_catalogue_is_complete_and_consistent() -> None:
    assert len(TICK_TOPICS) == 9  # messages per sensor tick
    assert len(TOPICS_BY_NAME) == len(TOPICS) == 10
    assert all(t.per_tick for t in TICK_TOPICS) and not FXLMS_WEIGHTS.per_tick
    assert JOINT_NAMES == ("drive", "gear", "pinion", "load")
    store = get_typestore(Stores.ROS2_HUMBLE)
    for topic in TOPICS:
        assert topic.name.startswith("/")
        assert topic.msgtype in store.types
        # Messages with a header carry a frame id ('' for JointState), others none.
        has_header = "header" in store.types[topic.msgtype].__dataclass_fields__
        assert (topic.frame_id is not None) == has_header, topic.name
        # The QoS names are rclpy's / rosbags' policy names.
        QosReliability[topic.qos.reliability.upper()]
        QosHistory[topic.qos.history.upper()]
        QosDurability[topic.qos.durability.upper()]
        assert topic.qos.depth >= 1


def test_every_mesh_field_has_a_unit_and_a_meaning() -> None:
    assert set(MESH_FIELD_UNITS) == set(MESH_FIELDS) == set(MESH_FIELD_DESCRIPTIONS)
    assert MESH_FIELD_UNITS["mesh_stiffness"] == "N/m"
    assert MESH_FIELD_UNITS["friction_moment_gear"] == "N m"
    assert MESH_FIELD_UNITS["contact_position"] == "1"


def test_layout_label_round_trips_and_rejects_bad_names() -> None:
    assert parse_layout_label(layout_label(MESH_FIELDS)) == MESH_FIELDS
    for bad in ([], ["a,b"], ["a b"], ["a", "a"], [""]):
        with pytest.raises(ParameterError, match="field names"):
            layout_label(bad)


def test_markdown_tables_list_every_topic_and_field() -> None:
    table = topics_markdown_table()
    lines = table.strip().splitlines()
    assert lines[0] == "| topic | type | frame | QoS | content |"
    assert len(lines) == 2 + len(TOPICS)
    for topic in TOPICS:
        assert f"`{topic.name}`" in table and f"`{topic.msgtype}`" in table
    assert "reliable, keep_last 1000, volatile" in table
    fields = mesh_fields_markdown_table()
    assert len(fields.strip().splitlines()) == 2 + len(MESH_FIELDS)
    assert "| 2 | `mesh_stiffness` | N/m |" in fields
