"""Which columns of the kernel's output row (physics.kernel.sample_period) each
per-sample sensor topic carries, and in which message field: the one mapping from a
sample row to the bag contract's messages. The nodes' byte templates (ros.wire), the
message objects (ros.messages) and the bag's tick batches (bag.tick_assembly) are all
built from it."""

from __future__ import annotations

from typing import NamedTuple

from gear_whine_ros.contract.topics import (
    ENCODER,
    GEAR_ANGULAR_ACCEL,
    GEAR_BEARING_IMU,
    MESH,
    PINION_ANGULAR_ACCEL,
    PINION_BEARING_IMU,
)
from gear_whine_ros.physics import kernel as kn


class RowField(NamedTuple):
    """A message field (its path in the message) and the row columns it holds."""

    path: str
    first: int  # the first column
    count: int  # how many: a sequence field if more than one

    @property
    def columns(self) -> slice:
        return slice(self.first, self.first + self.count)


ROW_FIELDS: dict[str, tuple[RowField, ...]] = {
    ENCODER.name: (RowField("position", kn.O_POS, 4), RowField("velocity", kn.O_VEL, 4)),
    GEAR_BEARING_IMU.name: (RowField("linear_acceleration.x", kn.O_ACC, 1),
                            RowField("linear_acceleration.y", kn.O_ACC + 1, 1)),
    PINION_BEARING_IMU.name: (RowField("linear_acceleration.x", kn.O_ACC + 2, 1),
                              RowField("linear_acceleration.y", kn.O_ACC + 3, 1)),
    GEAR_ANGULAR_ACCEL.name: (RowField("accel.angular.z", kn.O_ALPHA + 1, 1),),
    PINION_ANGULAR_ACCEL.name: (RowField("accel.angular.z", kn.O_ALPHA + 2, 1),),
    MESH.name: (RowField("data", kn.O_MESH, kn.N_OUT - kn.O_MESH),),
}
SENSOR_TOPICS: tuple[str, ...] = tuple(ROW_FIELDS)  # the topics a sample row fills


def columns(topic: str) -> list[int]:
    """The row columns of a sensor topic's fields, in the order of its fields."""
    return [c for f in ROW_FIELDS[topic] for c in range(f.first, f.first + f.count)]
