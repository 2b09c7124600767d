"""physics.row_fields: every sensor topic of the bag contract takes its fields from the
kernel's row, each column once, into fields its message has."""

from __future__ import annotations

import numpy as np

from gear_whine_ros.bag.cdr_template import topic_template
from gear_whine_ros.bag.tick_assembly import tick_batch
from gear_whine_ros.contract.topics import MESH_FIELDS, TICK_TOPICS, TOPICS_BY_NAME
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.row_fields import ROW_FIELDS, SENSOR_TOPICS, columns

TORQUES_AND_WEIGHTS = {"/drive/steady_torque", "/drive/torque_ripple", "/drive/torque",
                       "/fxlms/weights"}


def test_every_per_tick_topic_but_the_torques_and_weights_comes_from_the_row() -> None:
    assert set(SENSOR_TOPICS) == {t.name for t in TICK_TOPICS} - TORQUES_AND_WEIGHTS


def test_each_row_column_goes_to_one_field_and_all_are_in_the_row() -> None:
    used = [c for topic in SENSOR_TOPICS for c in columns(topic)]
    assert len(used) == len(set(used))
    # Every column but the drive's and the load's angular acceleration (no angular
    # accelerometer there on the paper's rig).
    assert set(range(kn.N_OUT)) - set(used) == {kn.O_ALPHA, kn.O_ALPHA + 3}


def test_the_fields_are_fields_of_the_topics_messages() -> None:
    for topic, fields in ROW_FIELDS.items():
        template = topic_template(TOPICS_BY_NAME[topic], MESH_FIELDS)
        for field in fields:
            _, shape = template.fields[field.path]
            assert int(np.prod(shape)) == field.count, (topic, field)


def test_the_bag_batch_carries_the_same_columns() -> None:
    rows = np.arange(3 * kn.N_OUT, dtype=float).reshape(3, kn.N_OUT)
    zeros = np.zeros(3)
    batch = tick_batch(np.arange(3), rows, zeros, zeros, zeros)
    np.testing.assert_array_equal(batch.position, rows[:, columns("/rig/encoder")[:4]])
    np.testing.assert_array_equal(batch.gear_bearing_accel,
                                  rows[:, columns("/rig/gear_bearing/imu")])
    np.testing.assert_array_equal(batch.pinion_angular_accel,
                                  rows[:, columns("/rig/pinion/angular_acceleration")[0]])
    np.testing.assert_array_equal(batch.mesh, rows[:, columns("/rig/mesh")])
