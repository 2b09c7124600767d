"""plant_node: the 8-DOF rig as a ROS 2 node (thin, on physics.plant).

Each tick k (simulation time t_k = k T) the plant has integrated [t_(k-1), t_k] under
the drive torque M_d commanded for t_(k-1), publishes its sensors and ground truth
stamped t_k, and takes the commands that answer tick k (stamped t_k): M_d = T_s + y,
published on /drive/torque stamped t_k and applied (zero-order hold) over the next
period, the offline runner's timing exactly (simulate.py).

* lockstep (default): the plant publishes /clock and advances only once every
  active controller has answered the tick (command_gate.CommandGate); a silent PID
  is an error naming it, a silent FxLMS is dropped and its ripple fades out. It
  never leads the recorder by more than `recorder_window` ticks, so no message is
  overwritten in a publisher's history before it is recorded.
* realtime: ticks are paced by the wall clock and nobody is waited for; each tick
  applies the latest command (realtime.LatestCommands), and the deadline misses,
  command age, jitter and latency are measured (realtime.TimingStats), published on
  /rig/timing and printed at shutdown.

Sensor messages go out as patched CDR templates (ros.wire): a tick costs a few
microseconds of serialisation instead of a few hundred.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int64

from gear_whine_ros.command_gate import CommandGate
from gear_whine_ros.errors import GraphError, InputFileError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.plant_options import PlantOptions
from gear_whine_ros.realtime import LatestCommands, TimingStats, format_timing
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.parameters import declare
from gear_whine_ros.ros.runtime import SPIN_STEP, qos, run_node
from gear_whine_ros.ros.wire import SENSOR_TOPICS, MessageReader, TickWire
from gear_whine_ros.topics import (
    DRIVE_TORQUE,
    RECORDER_PROGRESS,
    RIG_TIMING,
    STEADY_TORQUE,
    TOPICS_BY_NAME,
    TORQUE_RIPPLE,
)

SETTLE = 0.5  # [s] after discovery, for the peers' side of the matching to complete
FINAL_WAIT = 10.0  # [s] longest wait for the recorder to confirm the last tick
LATENCY_RING = 4096  # ticks whose publish times are kept for the latency
DRAIN_MAX = 64  # callbacks handled at most before a realtime tick


class PlantNode(Node):
    """Sensors out, commands in; see the module docstring for the timing."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("plant_node", **kwargs)
        self.rig = declare(self, RigParameters)
        self.options = declare(self, PlantOptions)
        self.plant = Plant(self.rig)
        self.plant.reset()
        Plant(self.rig).step_row(0.0)  # compile before appearing on the graph (pid_node)
        self.period_ns = round(self.plant.period * 1e9)
        self.wire = TickWire()
        self.sensor_pubs = [(topic, self.create_publisher(
            messages.message_class(TOPICS_BY_NAME[topic].msgtype), topic,
            qos(TOPICS_BY_NAME[topic]))) for topic in SENSOR_TOPICS]
        self.torque_pub = self.create_publisher(WrenchStamped, DRIVE_TORQUE.name,
                                                qos(DRIVE_TORQUE))
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.timing_pub = self.create_publisher(Float64MultiArray, RIG_TIMING.name,
                                                qos(RIG_TIMING))
        self.clock_every = max(1, round(self.rig.sensor_rate / self.options.clock_rate))
        # What the PID's preset answers before its first tick (control.pid.preset).
        self.initial_steady = (self.plant.static_drive_torque
                               if self.rig.start == "feedforward" else 0.0)
        optional = (TORQUE_RIPPLE.name,) if self.options.fxlms else ()
        fade_ticks = max(1, round(self.options.ripple_fade / self.plant.period))
        self.gate = CommandGate((STEADY_TORQUE.name,), optional, fade_ticks=fade_ticks)
        self.latest = LatestCommands({STEADY_TORQUE.name: self.initial_steady}, optional,
                                     round(self.options.command_max_age * 1e9), fade_ticks)
        self.stats = TimingStats(self.plant.period)
        self.published_at = [math.nan] * LATENCY_RING
        self.progress = -1
        self.invalid_commands = 0
        self.callbacks = 0
        self.readers = {spec.name: MessageReader(spec, ("wrench.torque.z",))
                        for spec in (STEADY_TORQUE, TORQUE_RIPPLE)}
        for spec in (STEADY_TORQUE, TORQUE_RIPPLE):
            self.create_subscription(WrenchStamped, spec.name,
                                     lambda data, name=spec.name: self.on_command(name, data),
                                     qos(spec), raw=True)
        self.create_subscription(Int64, RECORDER_PROGRESS.name, self.on_progress,
                                 qos(RECORDER_PROGRESS))
        self.realtime = self.options.mode == "realtime"
        self.ticks = 0
        self.wall = 0.0

    # ---------------------------------------------------------------- callbacks
    def on_command(self, name: str, data: bytes) -> None:
        self.callbacks += 1
        read = self.readers[name].read(data)
        if read is None:
            self.invalid_commands += 1
            if self.invalid_commands == 1:
                self.get_logger().warning(f"{name}: a malformed command ignored (reported "
                                          "once)")
            return
        stamp, (value,) = read
        if self.realtime:
            if self.latest.offer(name, stamp, value):
                sent = self.published_at[(stamp // self.period_ns) % LATENCY_RING]
                self.stats.answer(time.perf_counter() - sent)
        else:
            self.gate.offer(name, stamp, value)

    def drain(self, spin) -> None:
        """Handle the callbacks that are ready now (spin_once handles one per call)."""
        for _ in range(DRAIN_MAX):
            before = self.callbacks
            spin(0.0)
            if self.callbacks == before:
                return

    def on_progress(self, msg: Int64) -> None:
        self.callbacks += 1
        self.progress = max(self.progress, int(msg.data))

    # ---------------------------------------------------------------- one tick
    def stamp(self, k: int) -> int:
        """Stamp of tick k [ns], computed as the offline runner does."""
        return round(k * self.plant.period * 1e9)

    def publish_sensors(self, k: int, stamp: int, values: list[float]) -> None:
        for topic, pub in self.sensor_pubs:  # the encoder first: every controller needs it
            pub.publish(self.wire.sensor(topic, stamp, values))
        if k % self.clock_every == 0:
            self.clock_pub.publish(Clock(clock=messages.stamp(stamp)))

    def publish_torque(self, stamp: int, value: float) -> None:
        self.torque_pub.publish(self.wire.torque(DRIVE_TORQUE.name, stamp, value))

    def log_messages(self, lines: list[str]) -> None:
        for line in lines:
            self.get_logger().warning(line)

    # ---------------------------------------------------------------- the run
    def run(self, spin: Callable[[float], None], stopped: Callable[[], bool]) -> int:
        """Wait for the peers, run ticks until the duration or a stop; print the summary."""
        self.clock_pub.publish(Clock(clock=messages.stamp(0)))  # now() = 0 for every node
        self.wait_for_peers(spin, stopped)
        last = (round(self.options.duration / self.plant.period)
                if self.options.duration > 0 else None)
        self.get_logger().info(f"every peer is there: {self.options.mode}, "
                               f"{self.rig.sensor_rate:g} Hz, ticking")
        start = time.perf_counter()
        try:
            if self.realtime:
                self.run_realtime(spin, stopped, last)
            else:
                self.run_lockstep(spin, stopped, last)
        finally:
            self.wall = time.perf_counter() - start
            self.finish(spin)
        return 0

    def run_lockstep(self, spin, stopped, last: int | None) -> None:
        command = self.initial_steady
        window = self.options.recorder_window * self.period_ns
        k = 0
        while not stopped() and (last is None or k < last):
            k += 1
            row = self.plant.step_row(command).tolist()
            stamp = self.stamp(k)
            self.gate.start_tick(stamp)
            self.publish_sensors(k, stamp, row)
            if not self.wait(spin, stopped, self.gate.ready, self.options.command_timeout):
                if stopped():
                    break
                silent = self.gate.time_out()
                self.log_messages(self.gate.take_messages())
                if silent:
                    raise GraphError(self.silence(silent, stamp))
            self.log_messages(self.gate.take_messages())
            command = self.gate.total()
            self.publish_torque(stamp, command)
            self.ticks = k
            if self.options.recorder and stamp - self.progress > window:
                self.wait_for_recorder(spin, stopped, stamp - window)

    def raise_priority(self) -> None:
        """SCHED_FIFO for the pacing loop: the other nodes cannot preempt a tick."""
        priority = self.options.realtime_priority
        if priority == 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as exc:
            self.get_logger().warning(f"no real-time priority ({exc}): ticks may be late "
                                      "when the other nodes compete for the CPU")

    def run_realtime(self, spin, stopped, last: int | None) -> None:
        period = self.plant.period
        self.raise_priority()
        k = 0
        due = time.perf_counter() + period
        next_stats = due + self.options.stats_period
        while not stopped() and (last is None or k < last):
            self.drain(spin)  # every command that has arrived, also when running late
            while (now := time.perf_counter()) < due:  # and more until the tick is due
                spin(due - now)
            stamp = self.stamp(k)
            command = self.latest.apply(stamp)  # the M_d applied from t_k on
            self.log_messages(self.latest.take_messages())
            if k > 0:
                self.publish_torque(stamp, command)
            k += 1
            row = self.plant.step_row(command).tolist()
            stamp = self.stamp(k)
            self.published_at[k % LATENCY_RING] = time.perf_counter()
            self.publish_sensors(k, stamp, row)
            self.ticks = k
            finish = time.perf_counter()
            self.stats.tick(due, now, finish,
                            self.latest.age_ticks(STEADY_TORQUE.name, self.stamp(k - 1),
                                                  self.period_ns))
            # The next tick is due one period later; after an overrun (a missed deadline)
            # the schedule restarts from now instead of running a burst of late ticks.
            due = max(due + period, finish)
            if finish >= next_stats:
                next_stats = finish + self.options.stats_period
                self.publish_timing()
        if k > 0:  # the command for the last tick, so every topic has one per tick
            self.drain(spin)
            self.publish_torque(self.stamp(k), self.latest.apply(self.stamp(k)))

    def publish_timing(self) -> None:
        window = self.stats.window()  # since the last publication: percentiles stay cheap
        self.timing_pub.publish(messages.labelled_array(tuple(window), list(window.values())))

    # ---------------------------------------------------------------- waiting
    def wait(self, spin, stopped, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until done() or the timeout [s] (wall clock) or a stop; True if done.
        """
        if done():
            return True
        deadline = time.monotonic() + timeout
        while not stopped():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return done()
            spin(min(remaining, SPIN_STEP))
            if done():
                return True
        return False

    def wait_for_recorder(self, spin, stopped, needed: int) -> None:
        """Back-pressure: wait until the recorder holds the tick at `needed` [ns]."""
        timeout = self.options.command_timeout
        if not self.wait(spin, stopped, lambda: self.progress >= needed, timeout) and \
                not stopped():
            raise GraphError(f"recorder_node holds ticks up to {self.progress / 1e9:.4f} s "
                             f"only, {timeout:g} s after the tick at {needed / 1e9:.4f} s: "
                             "it is not keeping up or has stopped")

    def missing_peers(self) -> list[str]:
        missing = []
        if self.count_publishers(STEADY_TORQUE.name) == 0:
            missing.append(f"pid_node (nobody publishes {STEADY_TORQUE.name})")
        if self.options.fxlms and self.count_publishers(TORQUE_RIPPLE.name) == 0:
            missing.append(f"fxlms_node (nobody publishes {TORQUE_RIPPLE.name})")
        if self.options.recorder:
            unrecorded = [t for t, p in self.sensor_pubs if p.get_subscription_count() == 0]
            if self.count_publishers(RECORDER_PROGRESS.name) == 0 or unrecorded:
                missing.append("recorder_node (start it, or set recorder:=false)")
        encoder = self.sensor_pubs[0][1]
        readers = 1 + int(self.options.fxlms) + int(self.options.recorder)
        if not missing and encoder.get_subscription_count() < readers:
            missing.append(f"{readers} subscribers of /rig/encoder (have "
                           f"{encoder.get_subscription_count()})")
        return missing

    def wait_for_peers(self, spin, stopped) -> None:
        if not self.wait(spin, stopped, lambda: not self.missing_peers(),
                         self.options.startup_timeout):
            if stopped():
                return
            raise GraphError(f"waited {self.options.startup_timeout:g} s for "
                             f"{'; '.join(self.missing_peers())}")
        settle = time.monotonic() + SETTLE
        while time.monotonic() < settle and not stopped():
            spin(SETTLE / 10)

    def silence(self, topics: list[str], stamp: int) -> str:
        names = []
        for topic in topics:
            nodes = sorted({i.node_name for i in self.get_publishers_info_by_topic(topic)})
            names.append(f"{', '.join(nodes)} (on {topic})" if nodes
                         else f"nobody publishes {topic} any more")
        return (f"lockstep: no answer to the tick at {stamp / 1e9:.4f} s within "
                f"{self.options.command_timeout:g} s from {'; '.join(names)}")

    # ---------------------------------------------------------------- the end
    def finish(self, spin) -> None:
        if self.options.recorder and self.ticks:
            last = self.stamp(self.ticks)
            if not self.wait(spin, lambda: False, lambda: self.progress >= last, FINAL_WAIT):
                self.get_logger().warning(f"recorder_node confirmed ticks up to "
                                          f"{max(self.progress, 0) / 1e9:.4f} s of "
                                          f"{last / 1e9:.4f} s")
        summary = self.summary()
        print(f"plant_node: {summary['mode']}, {self.ticks} ticks = "
              f"{summary['simulated_s']:.4f} s simulated in {self.wall:.3f} s "
              f"({summary['real_time_factor']:.3f}x real time)", flush=True)
        if self.realtime:
            print(f"plant_node: {format_timing(self.stats.summary())}", flush=True)
        if self.options.summary_file:
            path = Path(self.options.summary_file)
            try:
                path.write_text(json.dumps(summary, indent=2) + "\n")
            except OSError as exc:
                raise InputFileError(f"summary_file {path}: {exc.strerror}") from None

    def summary(self) -> dict[str, object]:
        simulated = self.ticks * self.plant.period
        out: dict[str, object] = {
            "mode": self.options.mode, "ticks": self.ticks, "simulated_s": simulated,
            "wall_s": self.wall, "sensor_rate_hz": self.rig.sensor_rate,
            "real_time_factor": simulated / self.wall if self.wall > 0 else 0.0,
            "cpu_s": time.process_time(),
        }
        if self.realtime:
            out["timing"] = self.stats.summary()
        return out


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, "plant_node", args)


if __name__ == "__main__":
    sys.exit(main())
