"""recorder_node: records the rig's run to a rosbag2 (MCAP) bag, every sample, losing nothing.

The plant sends what it sampled and what its motor applied from each sample on in
blocks, in every transport (/rig/record_block); the recorder writes the per-sample
topics of the bag contract from them, one message per tick, with the offline runner's
writer (bag.rig_bag, bag.tick_assembly): the same bytes as `gear-whine simulate`
writes for the same samples. /fxlms/weights: the weights the FxLMS sent in its
coefficients (/drive/ripple_coefficients with blocks and the topic sink, else its
report /fxlms/coefficients), stamped with their time, after each control block that
holds a tenth tick (transport.weights_due, as the offline runner records them).
/rig/timing and /diagnostics get the latest tick; the nodes' latched settings (/rig/config,
/fxlms/config) the tick written when they came, and the metadata's custom_data. Messages
are taken serialized, without a callback each (ros.taps).

/diagnostics is global (every rig of the domain publishes there): the recorder keeps
the statuses of its own rig, those whose names start with a node of its own namespace
('/rig1/plant_node: timing' for a recorder in /rig1, '/plant_node: timing' in the
root; ros.diagnostics.rig_statuses), and drops the rest unrecorded. The statuses keep
their full names in the bag.

The recorder tells the plant how far it got (/recorder/progress: the latest tick it
holds), so in lock-step the plant never outruns it by more than the topics' history.
It announces /recorder/progress only once it holds the plant's latched settings
(/rig/config) and, with `fxlms` (an FxLMS sends weights), has matched the publisher of
those weights: the plant waits for that publisher before it starts, and discovery
between two processes can take seconds, longer than a short run.
Ticks are written HOLD of simulated time behind the newest and HOLD_WALL after they
came (weights from another node may come later than the ticks they follow), all of
them once nothing has come for QUIET. On SIGINT/SIGTERM it takes what is still
arriving (until the topics are quiet, at most DRAIN_LIMIT) and finalises the bag. A chunk is
closed at 1 MiB, or after `chunk_period` at the first moment nothing waits to be
recorded, and handed to the OS at once, so after a SIGKILL the bag holds everything up
to then (`gear-whine bag repair`); a write error (disk full) stops the recorder with
one line, keeping the closed chunks.
"""

from __future__ import annotations

import sys
import time
from collections import deque

from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Int64, String

from gear_whine_ros.bag.rig_bag import RigBagWriter
from gear_whine_ros.bag.tick_assembly import TickAssembler, record_stamps, ticks_batch
from gear_whine_ros.contract import run_config
from gear_whine_ros.contract.run_config import FXLMS_CONFIG, RIG_CONFIG
from gear_whine_ros.contract.topics import (
    DIAGNOSTICS,
    FXLMS_COEFFICIENTS,
    RECORD_BLOCK,
    RECORDER_PROGRESS,
    RIG_TIMING,
    RIPPLE_COEFFICIENTS,
)
from gear_whine_ros.control.fxlms import weight_fields
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.health import Health, recording_health
from gear_whine_ros.rig.recorder_options import RecorderOptions
from gear_whine_ros.rig.transport import (
    COEFFICIENT_COLUMNS,
    ORDER_ROWS,
    RECORD_COLUMNS,
    SAMPLE_ROWS,
    Transport,
    harmonic_from_rows,
    stamp_ns,
    weights_due,
)
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.block_wire import BlockWire
from gear_whine_ros.ros.diagnostics import DiagnosticsPublisher, rig_statuses
from gear_whine_ros.ros.parameters import declare
from gear_whine_ros.ros.runtime import qos, run_node
from gear_whine_ros.ros.taps import Taps

COEFFICIENTS = (RIPPLE_COEFFICIENTS.name, FXLMS_COEFFICIENTS.name)
CONFIGS = (RIG_CONFIG.name, FXLMS_CONFIG.name)
AS_THEY_COME = {spec.name: spec for spec in (RIG_TIMING, DIAGNOSTICS)}  # recorded unchanged
PROGRESS_EVERY = 0.01  # [s] wall clock between progress messages, at most
POLL = 0.001  # [s] wait when nothing has arrived
QUIET = 0.3  # [s] without a message before a stopping recorder closes the bag
DRAIN_LIMIT = 5.0  # [s] longest a stopping recorder keeps taking messages
HOLD = 0.2  # [s of simulated time] ticks wait this long for their weights,
HOLD_WALL = 2.0  # [s] and this long since they came: a slow lock-step run, or a
#                  discovery that completes late under load, brings weights later
WRITE_EVERY = 0.1  # [s of simulated time] ticks gathered before a write


class RecorderNode(Node):
    """Block and weight messages in, the per-sample bag out."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("recorder_node", **kwargs)
        options = declare(self, RecorderOptions)
        output, self.chunk_period, self.fxlms = (options.output, options.chunk_period,
                                                 options.fxlms)
        self.transport = declare(self, Transport)
        self.period_ns = RigParameters(sensor_rate=options.sensor_rate).sensor_period * 1e9
        self.writer = RigBagWriter(output, extra_topics=(RIG_TIMING, DIAGNOSTICS))
        self.assembler = TickAssembler(hold_ns=round(HOLD * 1e9),
                                       period_ns=round(self.period_ns))
        self.record_wire = BlockWire(SAMPLE_ROWS, RECORD_COLUMNS)
        self.coefficient_wire = BlockWire(ORDER_ROWS, COEFFICIENT_COLUMNS)
        self.chunk_closed_at = self.taken_at = time.monotonic()
        self.latest_stamp = 0
        # /rig/timing and /diagnostics: (topic, latest tick, bytes), written once it is.
        self.timing: deque[tuple[str, int, bytes]] = deque()
        self.arrivals: deque[tuple[int, float]] = deque()  # (latest tick, when it came)
        self.written_arrival = -1  # [ns] the latest tick that came HOLD_WALL ago
        self.malformed: dict[str, int] = {}
        self.configs: dict[str, str] = {}  # topic: the settings recorded
        self.pending_configs: list[str] = []  # written with the next ticks
        self.progress_pub = None  # created once the weights' publisher is matched
        self.progress = -1
        self.progress_sent_at = 0.0
        # The loop takes the messages itself, all that have arrived, every POLL s. The
        # plant's streams and the FxLMS's weights on participants of their own: a killed
        # FxLMS must not hold up the samples (ros.taps).
        def tapped(specs):
            return {spec: qos(spec) for spec in specs}

        self.taps = Taps(self, "recorder_node_taps", tapped((RECORD_BLOCK, RIG_TIMING)))
        # The settings too: a reader on the writer's own participant (the plant in a
        # composed rig) that matched after the one latched message was not sent it
        # (Fast DDS, measured); from another participant it is.
        self.weight_taps = Taps(self, "recorder_node_weights",
                                tapped((RIPPLE_COEFFICIENTS, FXLMS_COEFFICIENTS, RIG_CONFIG,
                                        FXLMS_CONFIG)),
                                own_participant=True)
        # Every node's health (its rig's kept), a killed FxLMS's too, on a third
        # participant and best effort: a best-effort reader never waits for a lost
        # sample's repair, so it keeps draining what the plant sends it (a stalled
        # reader of the plant's can hold up the plant's sending, and with it the samples).
        best_effort = qos(DIAGNOSTICS)
        best_effort.reliability = ReliabilityPolicy.BEST_EFFORT
        self.health_taps = Taps(self, "recorder_node_health", {DIAGNOSTICS: best_effort},
                                own_participant=True)
        self.all_taps = (self.taps, self.weight_taps, self.health_taps)
        self.diagnostics = DiagnosticsPublisher(self, self.health)

    # ---------------------------------------------------------------- messages
    def on_message(self, topic: str, data: bytes, sent_ns: int = 0) -> None:
        if topic == RECORD_BLOCK.name:
            rows = self.record_wire.decode(data)
            if rows is not None:
                stamps = record_stamps(rows[:, 0])
                self.assembler.add_ticks(stamps, rows[:, 1 : 1 + kn.N_OUT],
                                         rows[:, 1 + kn.N_OUT :])
                self.latest_stamp = max(self.latest_stamp, int(stamps[-1]))
                self.arrivals.append((self.latest_stamp, time.monotonic()))
                return
        elif topic in AS_THEY_COME and self.readable(topic, data):
            if topic == DIAGNOSTICS.name:  # the shared topic: this rig's statuses only
                data = rig_statuses(data, self.get_namespace())
            if data is not None:
                self.timing.append((topic, self.latest_stamp, data))
            return
        elif (topic in COEFFICIENTS and self.on_coefficients(data)) or (
                topic in CONFIGS and self.on_config(topic, data)):
            return
        self.malformed[topic] = self.malformed.get(topic, 0) + 1
        if self.malformed[topic] == 1:
            self.get_logger().warning(f"{topic}: a malformed message not recorded "
                                      "(reported once)")

    @staticmethod
    def readable(topic: str, data: bytes) -> bool:
        """Whether a message recorded as it came deserializes as its topic's type (from
        any node: another publisher's may be malformed)."""
        try:
            deserialize_message(data, messages.message_class(AS_THEY_COME[topic].msgtype))
        except Exception:  # rclpy says only that it failed, in several exception types
            return False
        return True

    def on_config(self, topic: str, data: bytes) -> bool:
        """A node's settings (latched: once per node, again from a node restarted): the
        first readable one of each topic is recorded, a later one that differs is said."""
        try:
            text = deserialize_message(data, String).data
            run_config.decode(topic, text, topic)
        except Exception:  # not a String, or not the settings' JSON
            return False
        if topic not in self.configs:
            self.configs[topic] = text
            self.pending_configs.append(topic)
        elif text != self.configs[topic]:
            self.get_logger().warning(f"{topic}: settings changed during the run; the bag "
                                      "keeps the first")
        return True

    def on_coefficients(self, data: bytes) -> bool:
        """The weights in an FxLMS's coefficients, after the control blocks that hold a
        tenth tick (the offline runner's)."""
        rows = self.coefficient_wire.decode(data)
        try:
            ripple = harmonic_from_rows(rows) if rows is not None else None
        except ValueError:
            ripple = None
        # Other orders than the first message's would be other columns: not recorded.
        if ripple is None or not self.learn(weight_fields(ripple.orders)):
            return False
        last = round(ripple.time * 1e9 / self.period_ns)  # the block's last tick
        if weights_due(last - self.transport.control_block + 1, last):
            self.assembler.add_weights(stamp_ns(ripple.time), ripple.weights)
        return True

    def learn(self, fields: tuple[str, ...]) -> bool:
        """The weights' columns, from the first weights seen; False if they differ."""
        if self.writer.weight_fields is None:
            self.writer.set_weight_fields(fields)
            self.assembler.expect_weights(len(fields))
        return fields == self.writer.weight_fields

    # ---------------------------------------------------------------- writing
    def write(self, flush: bool = False) -> None:
        """Write the ticks held long enough (all with `flush`), then the timing they
        precede."""
        old = time.monotonic() - HOLD_WALL
        upto = -1
        while self.arrivals and self.arrivals[0][1] <= old:
            upto = self.arrivals.popleft()[0]
        self.written_arrival = max(self.written_arrival, upto)
        ticks = self.assembler.take(flush, self.written_arrival)
        if len(ticks):
            self.writer.write(ticks_batch(ticks, with_weights=len(ticks.weights_stamps) > 0))
        if len(ticks):  # at the first tick written with them: no time added to the bag
            self.write_configs(int(ticks.stamps[0]))
        while self.timing and (flush or self.timing[0][1] <= self.assembler.written):
            topic, stamp, data = self.timing.popleft()
            self.writer.write_raw(topic, max(stamp, 0), data)

    def write_configs(self, at: int) -> None:
        """The settings that came since the last write, at tick `at` [ns]."""
        for topic in self.pending_configs:
            self.writer.write_config(topic, self.configs[topic], at)
        self.pending_configs.clear()

    def ready(self) -> bool:
        """Enough ticks beyond the holds for a write."""
        old = time.monotonic() - HOLD_WALL
        due = self.written_arrival
        for stamp, came in self.arrivals:  # in arrival order, stamps increasing
            if came > old:
                break
            due = stamp
        beyond = min(self.assembler.complete - self.assembler.hold_ns, due)
        return beyond - self.assembler.written >= WRITE_EVERY * 1e9

    def health(self) -> list[Health]:
        """/diagnostics: what is written and what was lost so far."""
        size = sum(f.stat().st_size for f in self.writer.path.glob("*.mcap"))
        a = self.assembler
        return [recording_health(sum(self.writer.counts.values()), size, a.lost_ticks,
                                 a.lost_weights, sum(self.malformed.values()))]

    def announced(self) -> bool:
        """Whether /recorder/progress is out: once the plant's settings (/rig/config) are
        in, and with `fxlms` once the weights' publisher, either coefficient topic's, is
        matched. A lock-step plant starts on it, so a run too short for the discovery of
        the plant's latched settings still records them."""
        if self.progress_pub is None and RIG_CONFIG.name in self.configs and (
                not self.fxlms or any(self.weight_taps.subscriptions[name].get_publisher_count()
                                      for name in COEFFICIENTS)):
            self.progress_pub = self.create_publisher(Int64, RECORDER_PROGRESS.relative,
                                                      qos(RECORDER_PROGRESS))
        return self.progress_pub is not None

    def update_progress(self) -> None:
        """Publish the latest tick held on both block streams, when it moved."""
        if not self.announced():
            return
        progress = self.assembler.complete
        now = time.monotonic()
        if progress != self.progress and now - self.progress_sent_at >= PROGRESS_EVERY:
            self.progress, self.progress_sent_at = progress, now
            self.progress_pub.publish(Int64(data=progress))

    def take(self) -> int:
        """Record every message that has arrived on the taken topics; how many."""
        return sum(self.take_topic(taps, name) for taps in self.all_taps
                   for name in taps.subscriptions)

    def take_topic(self, taps: Taps, name: str) -> int:
        taken = 0
        while (got := taps.take(name)) is not None:
            self.on_message(name, got[0], got[1].get("source_timestamp", 0))
            taken += 1
        return taken

    def run(self, spin, stopped) -> int:
        try:
            while not stopped():
                self.diagnostics.publish_due()
                if self.take():
                    self.taken_at = time.monotonic()
                    self.update_progress()
                    if self.ready():
                        self.write()
                    continue
                # Nothing waiting: the time to close a chunk (compressing it takes ms,
                # and messages arriving meanwhile queue in DDS, which drops beyond its
                # buffers and resends only after a heartbeat).
                if time.monotonic() - self.chunk_closed_at >= self.chunk_period:
                    # Quiet for a while: no weights can still be on their way to the held
                    # ticks, so every tick goes into the chunk (a killed recorder keeps it).
                    self.write(flush=time.monotonic() - self.taken_at >= QUIET)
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
                self.update_progress()
            else:
                spin(POLL)
        self.write(flush=True)
        self.write_configs(max(self.assembler.written, 0))  # a run that recorded no tick
        self.writer.close()
        a = self.assembler
        counts = {t: n for t, n in self.writer.counts.items() if n}
        lost = {"ticks": a.lost_ticks, "late weights": a.lost_weights}
        print(f"recorder_node: {sum(counts.values())} messages on {len(counts)} topics in "
              f"{self.writer.path}: " + ", ".join(f"{t} {n}" for t, n in counts.items())
              + "; lost: " + (", ".join(f"{n} {what}" for what, n in lost.items() if n)
                              or "none"), flush=True)

    def destroy_node(self) -> None:
        # Also after an error, in the constructor too: what was recorded stays readable.
        if hasattr(self, "writer"):
            self.writer.close()
        for taps in getattr(self, "all_taps", ()):
            taps.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, "recorder_node", args)


if __name__ == "__main__":
    sys.exit(main())
