"""recorder_node: records the rig topics to a rosbag2 (MCAP) bag, losing nothing.

Messages are taken serialized (`raw=True`) and written as they are: deserialising
every message would cost several times the recording (platform notes). The bag is
the offline runner's format (bag.raw_writer); log times are simulation time like
there: a stamped message's header.stamp; the i-th /rig/mesh message gets the stamp of
the i-th encoder message (both one per tick, in order), /fxlms/weights the stamp of
the ripple its node published just before it (by the DDS source timestamps).

The recorder tells the plant how far it got (/recorder/progress: the latest tick it
holds on every plant and PID topic), so in lock-step the plant never outruns it by
more than the topics' history. On SIGINT/SIGTERM it takes what is still arriving
(until the topics are quiet, at most DRAIN_LIMIT) and finalises the bag. A chunk is
closed at 1 MiB, or after `chunk_period` at the first moment nothing waits to be
recorded, and handed to the OS at once, so after a SIGKILL the bag holds everything
up to then (`gear-whine bag repair`); a write error (disk full) stops the recorder
with one line, keeping the closed chunks.
"""

from __future__ import annotations

import math
import sys
import time
from array import array
from collections import deque

from rclpy.node import Node
from std_msgs.msg import Int64

from gear_whine_ros.bag.raw_writer import RawBagWriter
from gear_whine_ros.errors import InputFileError, ParameterError
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.parameters import declare_value
from gear_whine_ros.ros.runtime import qos, run_node
from gear_whine_ros.ros.taps import Taps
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
POLL = 0.001  # [s] wait when nothing has arrived
RIPPLES_KEPT = 1000  # recent ripples' (publish time, stamp), to stamp the weights
QUIET = 0.3  # [s] without a message before a stopping recorder closes the bag
DRAIN_LIMIT = 5.0  # [s] longest a stopping recorder keeps taking messages


class RecorderNode(Node):
    """Raw subscriptions to the rig topics into one bag."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("recorder_node", **kwargs)
        output = declare_value(self, "output", "", "bag directory to create (must not exist)")
        if not isinstance(output, str) or not output:
            raise ParameterError("parameter 'output' must name the bag directory to create")
        self.chunk_period = declare_value(
            self, "chunk_period", 1.0,
            "[s] longest time between closed MCAP chunks: what a killed recorder can lose")
        if not (isinstance(self.chunk_period, float) and math.isfinite(self.chunk_period)
                and self.chunk_period > 0.0):
            raise ParameterError(f"parameter 'chunk_period' = {self.chunk_period!r} must be a "
                                 "finite number of seconds > 0")
        specs = {spec.name: spec for spec in RECORDED}
        self.writer = RawBagWriter(output, tuple(specs.values()))
        self.chunk_closed_at = time.monotonic()
        self.last: dict[str, int] = {}
        self.encoder_stamps = array("q")
        self.mesh_count = 0
        self.mesh_pending: deque[bytes] = deque()
        self.ripples: deque[tuple[int, int]] = deque(maxlen=RIPPLES_KEPT)  # (sent, stamp)
        self.progress_pub = self.create_publisher(Int64, RECORDER_PROGRESS.name,
                                                  qos(RECORDER_PROGRESS))
        self.progress = -1
        self.progress_sent_at = 0.0
        # The loop takes the recorded messages itself, all that have arrived, every POLL s.
        self.taps = Taps(self, "recorder_node_taps",
                         {spec.name: (messages.message_class(spec.msgtype), qos(spec))
                          for spec in specs.values()})

    def weights_stamp(self, sent_ns: int) -> int:
        """The stamp of the ripple its node published last before these weights."""
        self.take_topic(TORQUE_RIPPLE.name)
        for ripple_sent, stamp in reversed(self.ripples):
            if ripple_sent <= sent_ns:
                return stamp
        return self.last.get(TORQUE_RIPPLE.name, 0)

    def on_message(self, topic: str, data: bytes, sent_ns: int = 0) -> None:
        if topic == MESH.name:  # one per tick, like the encoder: the i-th has its stamp
            self.mesh_pending.append(data)
            self.write_mesh()
            return
        if topic == FXLMS_WEIGHTS.name:
            stamp = self.weights_stamp(sent_ns)
        elif TOPICS_BY_NAME.get(topic, RIG_TIMING).frame_id is None:
            stamp = self.last.get(ENCODER.name, 0)
        else:
            stamp = stamp_of(data)
            if stamp is None:
                return  # cannot be a message of this type: not recorded
        self.writer.write(topic, stamp, data)
        self.last[topic] = stamp
        if topic == ENCODER.name:
            self.encoder_stamps.append(stamp)
            self.write_mesh()
        elif topic == TORQUE_RIPPLE.name:
            self.ripples.append((sent_ns, stamp))

    def write_mesh(self, flush: bool = False) -> None:
        """Write the /rig/mesh messages whose encoder message (their stamp) is here.

        A mesh message can be taken before its tick's encoder message (the topics are
        polled in turn); it waits for it. `flush`: the end, the rest get the last stamp.
        """
        while self.mesh_pending and (flush or self.mesh_count < len(self.encoder_stamps)):
            i = self.mesh_count
            stamp = (self.encoder_stamps[i] if i < len(self.encoder_stamps)
                     else self.last.get(ENCODER.name, 0))
            self.writer.write(MESH.name, stamp, self.mesh_pending.popleft())
            self.mesh_count += 1
            self.last[MESH.name] = stamp

    def update_progress(self) -> None:
        """Publish the latest tick held on every progress topic seen, when it moved."""
        seen = [self.last[t] for t in PROGRESS_TOPICS if t in self.last]
        progress = min(seen) if seen else -1
        now = time.monotonic()
        if progress != self.progress and now - self.progress_sent_at >= PROGRESS_EVERY:
            self.progress, self.progress_sent_at = progress, now
            self.progress_pub.publish(Int64(data=progress))

    def take(self) -> int:
        """Record every message that has arrived on the recorded topics; how many."""
        return sum(self.take_topic(name) for name in self.taps.subscriptions)

    def take_topic(self, name: str) -> int:
        taken = 0
        while (got := self.taps.take(name)) is not None:
            self.on_message(name, got[0], got[1].get("source_timestamp", 0))
            taken += 1
        return taken

    def run(self, spin, stopped) -> int:
        try:
            while not stopped():
                if self.take():
                    self.update_progress()
                    continue
                # Nothing waiting: the time to close a chunk (compressing it takes ms,
                # and messages arriving meanwhile queue in DDS, which drops beyond its
                # buffers and resends only after a heartbeat).
                if time.monotonic() - self.chunk_closed_at >= self.chunk_period:
                    self.writer.close_chunk()
                    self.chunk_closed_at = time.monotonic()
                spin(POLL)  # this node's own events (parameters, clock), or a short wait
                self.update_progress()
            self.drain(spin)
        except OSError as exc:  # disk full, file too large, device gone: keep what is there
            self.writer.abort()
            raise InputFileError(
                f"cannot write bag {self.writer.path}: {exc.strerror or exc}; stopped "
                "recording, the closed chunks are kept (`gear-whine bag repair "
                f"{self.writer.path}` finalises them)") from None
        return 0

    def drain(self, spin) -> None:
        """Take what is still on its way, then finalise the bag."""
        start = last_count_at = time.monotonic()
        while time.monotonic() - last_count_at < QUIET and time.monotonic() - start < DRAIN_LIMIT:
            if self.take():
                last_count_at = time.monotonic()
            else:
                spin(POLL)
        self.write_mesh(flush=True)
        self.writer.close()
        counts = {t: n for t, n in self.writer.counts.items() if n}
        print(f"recorder_node: {sum(counts.values())} messages on {len(counts)} topics in "
              f"{self.writer.path}: " + ", ".join(f"{t} {n}" for t, n in counts.items()),
              flush=True)

    def destroy_node(self) -> None:
        self.writer.close()  # also on an error: what was recorded stays readable
        self.taps.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, "recorder_node", args)


if __name__ == "__main__":
    sys.exit(main())
