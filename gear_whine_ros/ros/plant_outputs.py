"""What the plant node publishes, and when (the node's loops say what; this says how).

* /rig/sensor_block: in blocks transport the controllers' input.
* /rig/record_block (the samples and the torques applied from each on): the
  recorder's input in every transport, one message per RECORD_BATCH of simulated time
  (whole blocks), sent once the commands answering its last block are known.
* The per-sample topics (physics.row_fields.SENSOR_TOPICS and /drive/torque; with blocks also
  /drive/torque_ripple, which no controller publishes then): every tick with samples
  transport, at the monitor rate (a block's last sample) with blocks; each only while
  somebody subscribes to it (the count is refreshed every REFRESH s), so an unwatched
  topic costs nothing. The bag holds every sample either way.
* /clock, every `clock_every` ticks of simulated time.

Everything goes out as serialized bytes (ros.wire, ros.block_wire): microseconds each.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    SENSOR_BLOCK,
    TOPICS_BY_NAME,
    TORQUE_RIPPLE,
)
from gear_whine_ros.physics.row_fields import SENSOR_TOPICS
from gear_whine_ros.rig.transport import RECORD_COLUMNS, SAMPLE_ROWS, SENSOR_COLUMNS
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.block_wire import BlockWire
from gear_whine_ros.ros.runtime import qos
from gear_whine_ros.ros.wire import TickWire

REFRESH = 0.2  # [s] wall clock between re-counts of a per-sample topic's subscribers
# [s] of simulated time per record message: at 10 kHz 100 ticks, every 5th block of 20;
# at most half the lock-step recorder window (500 ticks by default), which the plant
# waits on: rows it holds back are rows the recorder cannot confirm.
RECORD_BATCH = 0.01
TORQUES = (DRIVE_TORQUE.name, TORQUE_RIPPLE.name)


class PlantOutputs:
    """The plant's publishers; stamps in ns, times in s of simulation time."""

    def __init__(self, node: Node, period: float, block_size: int, clock_every: int,
                 blocks: bool, window: int, record_pub: Publisher) -> None:
        """`block_size`: ticks per control block; `window`: the recorder window [ticks];
        `record_pub`: /rig/record_block's publisher (ros.record_link)."""
        self.period = period
        self.block_size = block_size
        self.clock_every = clock_every
        self.wire = TickWire()
        self.sensor_wire = BlockWire(SAMPLE_ROWS, SENSOR_COLUMNS)
        self.record_wire = BlockWire(SAMPLE_ROWS, RECORD_COLUMNS)
        self.per_sample = (*SENSOR_TOPICS, *(TORQUES if blocks else TORQUES[:1]))
        self.publishers = {name: node.create_publisher(
            messages.message_class(TOPICS_BY_NAME[name].msgtype), TOPICS_BY_NAME[name].relative,
            qos(TOPICS_BY_NAME[name])) for name in self.per_sample}
        self.block_pub = node.create_publisher(Float64MultiArray, SENSOR_BLOCK.relative,
                                               qos(SENSOR_BLOCK))
        self.record_pub = record_pub
        self.clock_pub = node.create_publisher(Clock, "/clock", 10)
        self.watched: list[str] = []
        self.counted_at = -float("inf")
        self.record_ticks = max(block_size, min(round(RECORD_BATCH / period), window // 2))
        self.records: list[np.ndarray] = []  # rows gathered for the recorder
        self.gathered = 0

    # ---------------------------------------------------------------- per-sample topics
    def refresh(self, force: bool = False) -> None:
        """Re-count who subscribes to the per-sample topics (every REFRESH s)."""
        now = time.monotonic()
        if force or now - self.counted_at >= REFRESH:
            self.counted_at = now
            self.watched = [n for n in self.per_sample
                            if self.publishers[n].get_subscription_count() > 0]

    def samples(self, stamp: int, row: list[float]) -> None:
        """A tick's sensor topics, to whoever listens (the encoder first: every
        controller needs it)."""
        self.refresh()
        for name in self.watched:
            if name not in TORQUES:
                self.publishers[name].publish(self.wire.sensor(name, stamp, row))

    def torque(self, stamp: int, value: float, ripple: float | None = None) -> None:
        """M_d (and with blocks the ripple u) applied from the tick at `stamp` on, to
        whoever listens."""
        for name, v in zip(TORQUES, (value, ripple), strict=True):
            if v is not None and name in self.watched:
                self.publishers[name].publish(self.wire.torque(name, stamp, v))

    def clock(self, k: int, stamp: int) -> None:
        if k % self.clock_every == 0:
            self.clock_pub.publish(Clock(clock=messages.stamp(stamp)))

    def clock_passed(self, before: int, k: int, stamp: int) -> None:
        """/clock at tick k [stamp] if ticks before+1..k passed a multiple of clock_every."""
        if k // self.clock_every > before // self.clock_every:
            self.clock_now(stamp)

    def clock_now(self, stamp: int) -> None:
        self.clock_pub.publish(Clock(clock=messages.stamp(stamp)))

    # ---------------------------------------------------------------- blocks
    def sensor_block(self, times: np.ndarray, rows: np.ndarray) -> None:
        """The controllers' block: rows sampled at `times` [s]."""
        self.block_pub.publish(self.sensor_wire.encode(np.column_stack([times, rows])))

    def record(self, record: np.ndarray | None) -> None:
        """Record rows (RECORD_COLUMNS), if any: sent once RECORD_BATCH of simulated time
        is gathered (the recorder needs them soon, not each block alone)."""
        if record is not None:
            self.records.append(record)
            self.gathered += len(record)
            if self.gathered >= self.record_ticks:
                self.flush()

    def gather(self, time_s: float, row: np.ndarray, steady: float, ripple: float,
               drive: float) -> None:
        """samples transport: one tick's record row."""
        self.record(np.concatenate([[time_s], row, [steady, ripple, drive]])[None, :])

    def flush(self) -> None:
        """Send the record rows gathered so far."""
        if self.records:
            self.record_pub.publish(self.record_wire.encode(np.vstack(self.records)))
            self.records, self.gathered = [], 0
