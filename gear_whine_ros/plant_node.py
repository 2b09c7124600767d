"""plant_node: the 8-DOF rig as a ROS 2 node, on physics.plant (its tick loops live here too).

Transport (transport.py; parameters `transport`, `block_size`, shared by the graph):

* blocks (default): the plant integrates a block of block_size sensor periods under
  the commands answering the previous block (the steady torque held, the torque ripple
  synthesised at every physics step from the FxLMS's harmonic coefficients, or held
  from a drive's frames), then publishes /rig/sensor_block and gathers the previous
  block's record rows (its samples with the torques applied from each on, for the
  recorder's /rig/record_block); the per-sample topics go out at `monitor_rate` for ROS tools.
* samples: every tick goes out as a sensor block of one sample (and on the per-sample
  topics, to whoever subscribes), the PID and the FxLMS answer it, and M_d = T_s + y
  is commanded over the next period (the paper's timing).

The commands reach the rig through the inverter (physics.inverter, ideal by default);
/drive/torque is what it applies.

Either way the record rows go out in batches (ros.plant_outputs.RECORD_BATCH).

Timing mode (`mode`):

* lockstep (default): the plant publishes /clock and goes on only once every active
  controller has answered the block (tick) just published (command_gate.CommandGate):
  a silent PID is an error naming it, a silent FxLMS is dropped and its ripple fades
  out. It never leads the recorder by more than `recorder_window` ticks.
  Deterministic, and the offline runner's samples exactly (simulate.py).
* realtime: blocks paced against the monotonic clock, nobody waited for; each block
  applies the latest commands (realtime.LatestCommands: stale ones held or faded),
  catches up an overrun within its FIFO (`realtime_fifo`), counts the late and stale
  blocks and the commands that missed theirs, and measures jitter and latency
  (realtime.TimingStats, /rig/timing, the summary file, the verdict line at the end).
  The process runs with SCHED_FIFO, on a CPU of its own, memory locked and without
  garbage collection where permitted (core/realtime_setup.realtime_process, taken
  before the wait for the peers), and says what was not.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.contract.run_config import RIG_CONFIG, rig_settings
from gear_whine_ros.contract.topics import (
    RIG_TIMING,
    SENSOR_BLOCK,
    STEADY_TORQUE,
)
from gear_whine_ros.core.errors import GraphError, InputFileError
from gear_whine_ros.core.realtime_setup import (
    describe,
    no_garbage_collection,
    realtime_process,
)
from gear_whine_ros.offline.simulate import run_ticks
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.motor import HarmonicRipple, HeldRipple, MotorCommand
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.command_gate import CommandGate
from gear_whine_ros.rig.health import Health, commands_health, timing_health
from gear_whine_ros.rig.plant_options import PlantOptions
from gear_whine_ros.rig.realtime import LatestCommands, TimingStats, format_timing, verdict
from gear_whine_ros.rig.transport import RecordJoiner, Transport, tick_stamp
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.config_publisher import publish_config
from gear_whine_ros.ros.diagnostics import DiagnosticsPublisher
from gear_whine_ros.ros.parameters import declare
from gear_whine_ros.ros.plant_inputs import RIPPLE, STEADY, PlantInputs
from gear_whine_ros.ros.plant_outputs import PlantOutputs
from gear_whine_ros.ros.record_link import RecordLink
from gear_whine_ros.ros.runtime import SPIN_STEP, qos, run_node

SETTLE = 0.5  # [s] after discovery, for the peers' side of the matching to complete
FINAL_WAIT = 10.0  # [s] longest wait for the recorder to confirm the last tick
RECORDER_POLL = 0.001  # [s] between looks at the recorder's progress while waiting on it
LATENCY_RING = 4096  # blocks whose publish times are kept for the latency
DRAIN_MAX = 64  # callbacks handled at most before a realtime block


class PlantNode(Node):
    """Sensors out, commands in; see the module docstring for the timing."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("plant_node", **kwargs)
        self.rig = declare(self, RigParameters)
        self.options = declare(self, PlantOptions)
        self.transport = declare(self, Transport)
        sensors = declare(self, SensorParameters)
        inverter = declare(self, InverterParameters)
        self.plant = Plant(self.rig, sensors=sensors, inverter=inverter)
        self.schedule = None if self.rig.profiles.constant else self.rig.profiles
        self.plant.reset()
        warm = Plant(self.rig)  # compile before appearing on the graph (pid_node)
        warm.step_row(0.0)
        warm.step_block(1, MotorCommand(0.0))
        self.block = self.transport.control_block  # samples per control period
        self.period_ns = round(self.plant.period * 1e9)
        self.block_ns = self.period_ns * self.block
        clock_every = max(1, round(self.rig.sensor_rate / self.options.clock_rate))
        self.options.check_recorder_window(self.block)
        self.record_link = RecordLink(self)
        self.outputs = PlantOutputs(self, self.plant.period, self.block, clock_every,
                                    self.transport.blocks, self.options.recorder_window,
                                    self.record_link.publisher)
        self.timing_pub = self.create_publisher(Float64MultiArray, RIG_TIMING.relative,
                                                qos(RIG_TIMING))
        self.config_pub = publish_config(self, RIG_CONFIG, rig_settings(self.rig))
        # What the PID's preset answers before its first block (control.pid.preset).
        self.initial_steady = (self.plant.static_drive_torque
                               if self.rig.start == "feedforward" else 0.0)
        optional = (RIPPLE,) if self.options.fxlms else ()
        fade_samples = max(1.0, self.options.ripple_fade / self.plant.period)
        fade_periods = max(1.0, fade_samples / self.block)  # gate ticks: blocks
        self.fade_step = 1.0 / (fade_periods * self.block)  # per sample, while fading
        self.gate = CommandGate((STEADY,), optional, fade_ticks=fade_periods)
        self.latest = LatestCommands({STEADY: self.initial_steady}, optional,
                                     round(self.options.command_max_age * 1e9), fade_periods)
        self.stats = TimingStats(self.plant.period * self.block, self.options.realtime_fifo)
        self.published_at = [math.nan] * LATENCY_RING
        self.invalid: dict[str, int] = {}
        self.callbacks = 0
        self.realtime = self.options.mode == "realtime"
        self.inputs = PlantInputs(self, self.transport.blocks, self.on_command,
                                  self.on_invalid, self.realtime)
        rate = self.options.monitor_rate
        self.monitor_every = (0 if rate == 0 else
                              max(1, round(self.rig.sensor_rate / rate / self.block)))
        self.joiner = RecordJoiner()
        self.ticks = 0
        self.wall = 0.0
        self.started = math.nan  # [s] perf_counter at the first tick
        self.health_marks = (0, 0, 0)  # blocks, late blocks, invalid commands: last report
        # No timer: the plant's own loop publishes (publish_block, wait).
        self.diagnostics = DiagnosticsPublisher(self, self.health, timer=False,
                                                publisher=self.record_link.taps.node)

    # ---------------------------------------------------------------- callbacks
    def on_command(self, source: str, stamp: int, value: Any) -> None:
        self.callbacks += 1
        if not self.realtime:
            self.gate.offer(source, stamp, value)
        elif self.latest.offer(source, stamp, value):
            # Which block the answer is to: the stamps are rounded to ns (15 kHz: 66 667 ns
            # a tick), so divide by the exact block length and round.
            block = round(stamp / (self.plant.period * self.block * 1e9))
            sent = self.published_at[block % LATENCY_RING]
            self.stats.answer(time.perf_counter() - sent)

    def on_invalid(self, topic: str, why: str) -> None:
        self.callbacks += 1
        self.invalid[topic] = self.invalid.get(topic, 0) + 1
        if self.invalid[topic] == 1:
            self.get_logger().warning(f"{topic}: a malformed command ignored ({why}; "
                                      "reported once)")

    def drain(self, spin) -> None:
        """Handle the callbacks that are ready now (spin_once handles one per call)."""
        for _ in range(DRAIN_MAX):
            before = self.callbacks
            spin(0.0)
            if self.callbacks == before:
                return

    # ---------------------------------------------------------------- helpers
    def stamp(self, k: int) -> int:
        """Stamp of tick k [ns], computed as the offline runner does."""
        return tick_stamp(k, self.plant.period)

    def log_messages(self, lines: list[str]) -> None:
        for line in lines:
            self.get_logger().warning(line)

    def motor_command(self, held: Callable[[str], Any], gain: Callable[[str], float],
                      fading: Callable[[str], bool]) -> MotorCommand:
        """The motor's command for the next block from the gate's or latest's view."""
        steady = float(held(STEADY))
        if not self.options.fxlms:
            return MotorCommand(steady)
        ripple = held(RIPPLE)
        if not isinstance(ripple, HarmonicRipple | HeldRipple):
            ripple = None  # nothing received yet
        return MotorCommand(steady, ripple, gain(RIPPLE),
                            self.fade_step if fading(RIPPLE) else 0.0)

    def publish_block(self, rows: np.ndarray, applied: np.ndarray) -> None:
        """The block just integrated (its last tick is plant.ticks), the previous one's
        record, the monitors."""
        last = self.plant.ticks
        times = np.arange(last - len(rows) + 1, last + 1) * self.plant.period
        self.outputs.sensor_block(times, rows)
        self.outputs.record(self.joiner.add(times, rows, applied))
        blocks_done = last // self.block
        if self.monitor_every and blocks_done % self.monitor_every == 0:
            self.outputs.samples(self.stamp(last), rows[-1].tolist())
            self.outputs.torque(self.stamp(last - 1), float(applied[-1, 2]),
                                float(applied[-1, 1]))
        self.outputs.clock_passed(last - len(rows), last, self.stamp(last))
        self.diagnostics.publish_due()

    # ---------------------------------------------------------------- the run
    def run(self, spin: Callable[[float], None], stopped: Callable[[], bool]) -> int:
        """Wait for the peers, run until the duration or a stop; print the summary."""
        self.outputs.clock_now(0)  # now() = 0 for every node
        if self.realtime:  # before the wait: locking the memory takes seconds on a cold
            self.realtime_setup()  # machine, which must not delay the first block
        self.wait_for_peers(spin, stopped)
        last = (run_ticks(self.options.duration, self.plant.period, self.transport)
                if self.options.duration > 0 else None)
        what = (f"blocks of {self.transport.block_size}" if self.transport.blocks
                else "samples")
        self.get_logger().info(f"every peer is there: {self.options.mode}, "
                               f"{self.rig.sensor_rate:g} Hz, {what}, ticking")
        start = self.started = time.perf_counter()
        try:
            if self.transport.blocks:
                (self.run_realtime_blocks if self.realtime
                 else self.run_lockstep_blocks)(spin, stopped, last)
            elif self.realtime:
                self.run_realtime_samples(spin, stopped, last)
            else:
                self.run_lockstep_samples(spin, stopped, last)
        finally:
            self.wall = time.perf_counter() - start
            self.outputs.flush()
            self.finish(spin)
        return 0

    def run_lockstep_blocks(self, spin, stopped, last: int | None) -> None:
        command = MotorCommand(self.initial_steady)
        window = self.options.recorder_window * self.period_ns
        try:
            while not stopped() and (last is None or self.plant.ticks < last):
                self.load_for_next_call()
                rows, applied = self.plant.step_block(self.block, command)
                stamp = self.stamp(self.plant.ticks)
                self.gate.start_tick(stamp)
                self.publish_block(rows, applied)
                self.ticks = self.plant.ticks
                self.answers(spin, stopped, stamp)
                command = self.motor_command(self.gate.held, self.gate.gain,
                                             self.gate.fading)
                if self.options.recorder and stamp - self.record_link.progress > window:
                    self.wait_for_recorder(spin, stopped, stamp - window)
        finally:
            # The last block's record, with what the last commands apply from its end
            # on; also when a silent controller ends the run, so every tick made is kept.
            self.outputs.record(self.joiner.close(self.plant.applied_now(command)))

    def run_lockstep_samples(self, spin, stopped, last: int | None) -> None:
        command = self.initial_steady
        window = self.options.recorder_window * self.period_ns
        k = 0
        while not stopped() and (last is None or k < last):
            k += 1
            self.load_for_next_call()
            row = self.plant.step_row(command)
            stamp = self.stamp(k)
            self.gate.start_tick(stamp)
            self.outputs.sensor_block(np.array([k * self.plant.period]), row[None, :])
            self.outputs.samples(stamp, row.tolist())
            self.outputs.clock(k, stamp)
            self.answers(spin, stopped, stamp)
            steady = self.gate.value(STEADY)
            ripple = self.gate.value(RIPPLE) if self.options.fxlms else 0.0
            command = self.gate.total()
            applied = self.plant.drive_torque_now(command)  # through the inverter
            self.outputs.torque(stamp, applied)
            self.outputs.gather(k * self.plant.period, row, steady, ripple, applied)
            self.ticks = k
            if self.options.recorder and stamp - self.record_link.progress > window:
                self.wait_for_recorder(spin, stopped, stamp - window)

    def load_for_next_call(self) -> None:
        """The load profile's M_L at the start of the next block (tick), held over it."""
        if self.schedule is not None:
            self.plant.set_load_torque(float(self.schedule.load_torque(self.plant.time)))

    def answers(self, spin, stopped, stamp: int) -> None:
        """Lock-step: wait for every active controller's answer to the tick at `stamp`."""
        if not self.wait(spin, stopped, self.gate.ready, self.options.command_timeout):
            if stopped():
                return
            silent = self.gate.time_out()
            self.log_messages(self.gate.take_messages())
            if silent:
                raise GraphError(self.silence(silent, stamp))
            self.outputs.refresh(force=True)  # a controller that lost its topic?
        self.log_messages(self.gate.take_messages())

    def run_realtime_blocks(self, spin, stopped, last: int | None) -> None:
        period = self.plant.period * self.block
        with no_garbage_collection():
            due = time.perf_counter() + period
            next_stats = due + self.options.stats_period
            while not stopped() and (last is None or self.plant.ticks < last):
                if time.perf_counter() >= due:
                    self.drain(spin)  # running late: still every command that has come
                while (now := time.perf_counter()) < due:  # commands arrive meanwhile
                    spin(due - now)
                start_stamp = self.stamp(self.plant.ticks)
                self.latest.apply(start_stamp)
                self.log_messages(self.latest.take_messages())
                command = self.motor_command(self.latest.held, self.latest.gain,
                                             self.latest.fading)
                age = self.command_age(start_stamp)
                self.load_for_next_call()
                rows, applied = self.plant.step_block(self.block, command)
                self.published_at[(self.plant.ticks // self.block) % LATENCY_RING] = \
                    time.perf_counter()
                self.publish_block(rows, applied)
                self.ticks = self.plant.ticks
                due, next_stats = self.period_done(due, now, age, period, next_stats)
        if self.ticks:
            self.drain(spin)
            self.latest.apply(self.stamp(self.ticks))
            command = self.motor_command(self.latest.held, self.latest.gain,
                                         self.latest.fading)
            self.outputs.record(self.joiner.close(self.plant.applied_now(command)))

    def period_done(self, due: float, now: float, age: float, period: float,
                    next_stats: float) -> tuple[float, float]:
        """Realtime: a period's timing taken; the next deadline and the next /rig/timing
        [s, perf_counter]. An overrun within the FIFO is caught up on the same schedule;
        after a late period (the FIFO overflowed) the schedule restarts from now instead
        of running a burst of late periods (rig/realtime.py)."""
        finish = time.perf_counter()
        self.stats.tick(due, now, finish, age, self.latest.stale())
        if finish >= next_stats:
            next_stats = finish + self.options.stats_period
            self.publish_timing()
        late = finish > self.stats.deadline(due)
        return (finish if late else due + period), next_stats

    def command_age(self, start_stamp: int) -> float:
        """[blocks] of the oldest command held: 0 if it answers the block just before."""
        sources = (STEADY, RIPPLE) if self.options.fxlms else (STEADY,)
        ages = [self.latest.age_ticks(s, start_stamp, self.block_ns) for s in sources]
        return max((a for a in ages if math.isfinite(a)), default=math.nan)

    def run_realtime_samples(self, spin, stopped, last: int | None) -> None:
        period = self.plant.period
        k = 0
        row = self.plant.row  # step_row fills this buffer
        with no_garbage_collection():
            due = time.perf_counter() + period
            next_stats = due + self.options.stats_period
            while not stopped() and (last is None or k < last):
                self.drain(spin)  # every command that has arrived, also when running late
                while (now := time.perf_counter()) < due:  # and more until the tick is due
                    spin(due - now)
                stamp = self.stamp(k)
                command = self.latest.apply(stamp)  # the M_d commanded from t_k on
                self.log_messages(self.latest.take_messages())
                if k > 0:
                    applied = self.plant.drive_torque_now(command)
                    self.outputs.torque(stamp, applied)
                    self.outputs.gather(k * period, row, *self.held_torques(), applied)
                age = self.command_age(stamp)
                k += 1
                self.load_for_next_call()
                row = self.plant.step_row(command)
                stamp = self.stamp(k)
                self.published_at[k % LATENCY_RING] = time.perf_counter()
                self.outputs.sensor_block(np.array([k * period]), row[None, :])
                self.outputs.samples(stamp, row.tolist())
                self.outputs.clock(k, stamp)
                self.ticks = k
                due, next_stats = self.period_done(due, now, age, period, next_stats)
        if k > 0:  # the command for the last tick, so every topic has one per tick
            self.drain(spin)
            applied = self.plant.drive_torque_now(self.latest.apply(self.stamp(k)))
            self.outputs.torque(self.stamp(k), applied)
            self.outputs.gather(k * period, row, *self.held_torques(), applied)

    def held_torques(self) -> tuple[float, float]:
        """Realtime samples: (T_s, y) of the last apply."""
        ripple = (float(self.latest.held(RIPPLE)) * self.latest.gain(RIPPLE)
                  if self.options.fxlms else 0.0)
        return float(self.latest.held(STEADY)), ripple

    def health(self) -> list[Health]:
        """/diagnostics: the pacing and the controllers' commands since the last report."""
        invalid = sum(self.invalid.values()) + self.latest.invalid + sum(
            s.invalid for s in self.gate.sources.values())
        blocks, late = len(self.stats.lateness), self.stats.misses
        b0, l0, i0 = self.health_marks
        self.health_marks = (blocks, late, invalid)
        wall = time.perf_counter() - self.started
        factor = self.ticks * self.plant.period / wall if wall > 0 else 0.0
        topics = {STEADY: STEADY_TORQUE.name, RIPPLE: " or ".join(self.inputs.ripple_topics)}
        if self.realtime:
            silent = {topics[n]: s.stale for n, s in self.latest.sources.items()}
        else:
            silent = {topics[n]: s.dropped for n, s in self.gate.sources.items()}
        return [timing_health(self.realtime, blocks - b0, late - l0, factor),
                commands_health(silent, invalid - i0)]

    def publish_timing(self) -> None:
        window = self.stats.window()  # since the last publication: percentiles stay cheap
        self.timing_pub.publish(messages.labelled_array(tuple(window), list(window.values())))

    # ---------------------------------------------------------------- waiting
    def wait(self, spin, stopped, done: Callable[[], bool], timeout: float,
             step: float = SPIN_STEP) -> bool:
        """Spin until done() or the timeout [s] (wall clock) or a stop; True if done.
        `step` [s]: the longest spin between checks (what done() polls comes without
        waking the spin)."""
        if done():
            return True
        deadline = time.monotonic() + timeout
        while not stopped():
            self.diagnostics.publish_due()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return done()
            spin(min(remaining, step))
            if done():
                return True
        return False

    def wait_for_recorder(self, spin, stopped, needed: int) -> None:
        """Back-pressure: wait until the recorder holds the tick at `needed` [ns]."""
        timeout = self.options.command_timeout
        if not self.wait(spin, stopped, lambda: self.record_link.latest() >= needed, timeout,
                         step=RECORDER_POLL) and \
                not stopped():
            held = self.record_link.progress / 1e9
            raise GraphError(f"recorder_node holds ticks up to {held:.4f} s "
                             f"only, {timeout:g} s after the tick at {needed / 1e9:.4f} s: "
                             "it is not keeping up or has stopped")

    def missing_peers(self) -> list[str]:
        missing = []
        if self.count_publishers(STEADY_TORQUE.relative) == 0:
            missing.append(f"pid_node (nobody publishes {STEADY_TORQUE.name})")
        ripple_topics = self.inputs.ripple_topics
        if self.options.fxlms and not any(self.count_publishers(spec.relative)
                                          for spec in self.inputs.ripple_specs):
            missing.append(f"fxlms_node (nobody publishes {' or '.join(ripple_topics)})")
        if self.options.recorder and not self.record_link.connected():
            missing.append("recorder_node (start it, or set recorder:=false)")
        # The controllers' input: the sensor blocks (of one sample with samples).
        readers = 1 + int(self.options.fxlms)
        if not missing and self.count_subscribers(SENSOR_BLOCK.relative) < readers:
            missing.append(f"{readers} subscribers of {SENSOR_BLOCK.name} (have "
                           f"{self.count_subscribers(SENSOR_BLOCK.relative)})")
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
        self.outputs.refresh(force=True)

    def silence(self, topics: list[str], stamp: int) -> str:
        names = []
        for source in topics:
            specs = (STEADY_TORQUE,) if source == STEADY else self.inputs.ripple_specs
            topic = " or ".join(spec.name for spec in specs)
            nodes = sorted({i.node_name for spec in specs  # in this node's namespace
                            for i in self.get_publishers_info_by_topic(spec.relative)})
            names.append(f"{', '.join(nodes)} (on {topic})" if nodes
                         else f"nobody publishes {topic} any more")
        return (f"lockstep: no answer to the tick at {stamp / 1e9:.4f} s within "
                f"{self.options.command_timeout:g} s from {'; '.join(names)}")

    # ---------------------------------------------------------------- the end
    def finish(self, spin) -> None:
        if self.options.recorder and self.ticks:
            last = self.stamp(self.ticks)
            if not self.wait(spin, lambda: False, lambda: self.record_link.latest() >= last,
                             FINAL_WAIT, step=RECORDER_POLL):
                self.get_logger().warning(f"recorder_node confirmed ticks up to "
                                          f"{max(self.record_link.progress, 0) / 1e9:.4f} s of "
                                          f"{last / 1e9:.4f} s")
        summary = self.summary()
        print(f"plant_node: {summary['mode']}, {self.ticks} ticks = "
              f"{summary['simulated_s']:.4f} s simulated in {self.wall:.3f} s "
              f"({summary['real_time_factor']:.3f}x real time)", flush=True)
        if self.realtime:
            timing = self.stats.summary()
            print(f"plant_node: {format_timing(timing)}", flush=True)
            print(f"plant_node: {verdict(timing, self.rig.sensor_rate)}", flush=True)
        if self.options.summary_file:
            path = Path(self.options.summary_file)
            try:
                path.write_text(json.dumps(summary, indent=2) + "\n")
            except OSError as exc:
                raise InputFileError(f"summary_file {path}: {exc.strerror}") from None

    def realtime_setup(self) -> None:
        """SCHED_FIFO, the plant's CPU, memory locked (core/realtime_setup.py): what was
        not permitted said once, each in one line, and kept for the summary."""
        self.setup_refused = realtime_process(self.options.realtime_priority,
                                              self.options.realtime_cpu)
        for line in self.setup_refused:
            self.get_logger().warning(line)
        if not self.setup_refused:
            self.get_logger().info(f"real time: {describe(self.options.realtime_priority)}")

    def summary(self) -> dict[str, object]:
        simulated = self.ticks * self.plant.period
        out: dict[str, object] = {
            "mode": self.options.mode, "transport": self.transport.transport,
            "block_size": self.transport.block_size, "ticks": self.ticks,
            "simulated_s": simulated, "wall_s": self.wall,
            "sensor_rate_hz": self.rig.sensor_rate,
            "real_time_factor": simulated / self.wall if self.wall > 0 else 0.0,
            "cpu_s": time.process_time(),
            "invalid_commands": dict(self.invalid),
        }
        if self.realtime:
            out["timing"] = self.stats.summary()
            out["realtime_refused"] = list(getattr(self, "setup_refused", []))
        return out


    def destroy_node(self) -> None:
        if hasattr(self, "record_link"):  # a constructor that failed may have none
            self.record_link.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, "plant_node", args)


if __name__ == "__main__":
    sys.exit(main())
