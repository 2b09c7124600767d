"""recorder_node: records the rig topics to a rosbag2 (MCAP) bag, losing nothing.

Messages are taken serialized (`raw=True`) and written as they are: deserialising
every message would cost several times the recording (platform notes). The bag is
the offline runner's format (bag.raw_writer); log times are simulation time like
there: a stamped message's header.stamp; the i-th /rig/mesh message gets the stamp of
the i-th encoder message (both one per tick, in order), /fxlms/weights the stamp of
the ripple its node published just before it.

The recorder tells the plant how far it got (/recorder/progress: the latest tick it
holds on every plant and PID topic), so in lock-step the plant never outruns it by
more than the topics' history. On SIGINT/SIGTERM it takes what is still arriving
(until the topics are quiet) and finalises the bag.
"""

from __future__ import annotations

import sys
import time
from array import array

from rclpy.node import Node
from std_msgs.msg import Int64

from gear_whine_ros.bag.raw_writer import RawBagWriter
from gear_whine_ros.errors import ParameterError
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.parameters import declare_value
from gear_whine_ros.ros.runtime import SPIN_STEP, qos, run_node
from gear_whine_ros.ros.wire import SENSOR_TOPICS, stamp_of
from gear_whine_ros.topics import (
    DRIVE_TORQUE,
    ENCODER,
    FXLMS_WEIGHTS,
    MESH,
    RECORDER_PROGRESS,
    RIG_TIMING,
    STEADY_TORQUE,
    TOPICS,
    TOPICS_BY_NAME,
    TORQUE_RIPPLE,
)

RECORDED = (*TOPICS, RIG_TIMING)
# The topics whose latest common tick is the progress: the plant's and the PID's (the
# FxLMS may be stopped mid-run, and the plant goes on without it).
PROGRESS_TOPICS = (*SENSOR_TOPICS, DRIVE_TORQUE.name, STEADY_TORQUE.name)
PROGRESS_EVERY = 0.01  # [s] wall clock between progress messages, at most
QUIET = 0.3  # [s] without a message before a stopping recorder closes the bag
DRAIN_LIMIT = 5.0  # [s] longest a stopping recorder keeps taking messages


class RecorderNode(Node):
    """Raw subscriptions to the rig topics into one bag."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("recorder_node", **kwargs)
        output = declare_value(self, "output", "", "bag directory to create (must not exist)")
        if not isinstance(output, str) or not output:
            raise ParameterError("parameter 'output' must name the bag directory to create")
        specs = {spec.name: spec for spec in RECORDED}
        self.writer = RawBagWriter(output, tuple(specs.values()))
        self.last: dict[str, int] = {}
        self.encoder_stamps = array("q")
        self.mesh_count = 0
        self.received = 0
        self.progress_pub = self.create_publisher(Int64, RECORDER_PROGRESS.name,
                                                  qos(RECORDER_PROGRESS))
        self.progress = -1
        self.progress_sent_at = 0.0
        for spec in specs.values():
            self.create_subscription(messages.message_class(spec.msgtype), spec.name,
                                     lambda data, name=spec.name: self.on_message(name, data),
                                     qos(spec), raw=True)

    def on_message(self, topic: str, data: bytes) -> None:
        self.received += 1
        if topic == MESH.name:  # one per tick, like the encoder: the i-th has its stamp
            i = self.mesh_count
            self.mesh_count += 1
            stamp = (self.encoder_stamps[i] if i < len(self.encoder_stamps)
                     else self.last.get(ENCODER.name, 0))
        elif TOPICS_BY_NAME.get(topic, RIG_TIMING).frame_id is None:
            source = TORQUE_RIPPLE.name if topic == FXLMS_WEIGHTS.name else ENCODER.name
            stamp = self.last.get(source, 0)
        else:
            stamp = stamp_of(data)
            if stamp is None:
                return  # cannot be a message of this type: not recorded
            if topic == ENCODER.name:
                self.encoder_stamps.append(stamp)
        self.writer.write(topic, stamp, data)
        self.last[topic] = stamp

    def update_progress(self) -> None:
        """Publish the latest tick held on every progress topic seen, when it moved."""
        seen = [self.last[t] for t in PROGRESS_TOPICS if t in self.last]
        progress = min(seen) if seen else -1
        now = time.monotonic()
        if progress != self.progress and now - self.progress_sent_at >= PROGRESS_EVERY:
            self.progress, self.progress_sent_at = progress, now
            self.progress_pub.publish(Int64(data=progress))

    def run(self, spin, stopped) -> int:
        while not stopped():
            spin(SPIN_STEP if self.progress == -1 else PROGRESS_EVERY)
            self.update_progress()
        self.drain(spin)
        return 0

    def drain(self, spin) -> None:
        """Take what is still on its way, then finalise the bag."""
        start = last_count_at = time.monotonic()
        count = self.received
        while time.monotonic() - last_count_at < QUIET and time.monotonic() - start < DRAIN_LIMIT:
            spin(0.02)
            if self.received != count:
                count, last_count_at = self.received, time.monotonic()
        self.writer.close()
        counts = {t: n for t, n in self.writer.counts.items() if n}
        print(f"recorder_node: {sum(counts.values())} messages on {len(counts)} topics in "
              f"{self.writer.path}: " + ", ".join(f"{t} {n}" for t, n in counts.items()),
              flush=True)

    def destroy_node(self) -> None:
        self.writer.close()  # also on an error: what was recorded stays readable
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, "recorder_node", args)


if __name__ == "__main__":
    sys.exit(main())
