"""The plant's link to the recorder, on a DDS participant of its own.

/rig/record_block goes out and /recorder/progress comes in on a participant that
carries nothing else but the plant's /diagnostics (one participant more costs the
real-time loop jitter: bench/graph.py). The record stream is reliable: a sample lost
on its way (a full receive buffer on a loaded machine) is resent when the recorder
asks, and until then the recorder's reader withholds every later sample. The request
reaches the writer's participant; the plant's main participant also reads the
controllers' commands, and once a controller's process is killed its receive thread
can be held up for longer than a run, so the recording would stop at the lost sample
(ros.taps).
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, Int64

from gear_whine_ros.contract.topics import RECORD_BLOCK, RECORDER_PROGRESS
from gear_whine_ros.ros.runtime import qos
from gear_whine_ros.ros.taps import Taps


class RecordLink:
    """The record blocks' publisher and the recorder's progress [ns], taken on demand."""

    def __init__(self, node: Node) -> None:
        self.taps = Taps(node, f"{node.get_name()}_record",
                         {RECORDER_PROGRESS: qos(RECORDER_PROGRESS)}, own_participant=True)
        self.publisher = self.taps.node.create_publisher(
            Float64MultiArray, RECORD_BLOCK.relative, qos(RECORD_BLOCK))
        self.progress = -1  # [ns] the latest tick the recorder said it holds

    def latest(self) -> int:
        """The recorder's progress, with every report that has arrived taken in."""
        while (got := self.taps.take(RECORDER_PROGRESS.name)) is not None:
            self.progress = max(self.progress, int(deserialize_message(got[0], Int64).data))
        return self.progress

    def connected(self) -> bool:
        """Whether the recorder reads the records and reports its progress."""
        return (self.publisher.get_subscription_count() > 0
                and self.taps.subscriptions[RECORDER_PROGRESS.name].get_publisher_count() > 0)

    def destroy(self) -> None:
        self.taps.destroy()
