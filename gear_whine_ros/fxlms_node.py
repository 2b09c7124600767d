"""fxlms_node: the FxLMS torque-ripple controller as a ROS 2 node (thin, on control.fxlms).

Blocks transport (transport.py): for every /rig/sensor_block it runs the FxLMS update
on each sample (its encoder angle and speed, its error signal: a column of the block, or
for controller D the mesh-force estimate from the bearings' columns, control.error_source)
and answers with its
weights as harmonic coefficients, in force from the block's last sample on (the motor
synthesises the ripple from them). Samples transport: for every tick it pairs the
encoder message with the error-signal message of the same stamp, runs one update and
answers with the ripple for that tick. In real time (`realtime`) the blocks are read best
effort (ros/runtime.qos): a lost block is neither adapted on nor answered, and no later
one waits for it. Either answer goes through the torque sink
(ros/torque_sinks.py, chosen by the `drive.*` parameters: the ROS topic by default,
/drive/ripple_coefficients or /drive/torque_ripple, or an ODrive or CiA 402 drive
over CAN through the drive guard; the algorithm does not change). Before
`control_start` [s of the stamps' time] the controller answers zero (baseline).

The weights go to the recorder in coefficients (transport.COEFFICIENT_COLUMNS, raw
weights and the output gain): with blocks and the topic sink in the
/drive/ripple_coefficients it answers with, else on /fxlms/coefficients after every
tick whose index (stamp / period) is a multiple of ten (with blocks: after the block
holding such a tick), the ticks the offline runner records weights at.
/fxlms/weights, for viewers, goes out every `weights_every` ticks (blocks: after the
block holding such a tick) while somebody subscribes to it.

Observer mode (`observer: true`), against a replayed bag whose plant does not react:
the recorded error is taken as the disturbance d and the controller adapts on the
predicted error d + r instead, r being its ripple's effect through its own secondary-
path table (control/observer.py, the same prediction as `gear-whine whatif`). It still
publishes /drive/torque_ripple and /fxlms/weights; with a replayed controlled bag the
recorded ripple's effect stays in d (whatif subtracts it offline), and the replay must
not publish the recorded /drive/torque_ripple beside this node's.

Its settings go out once at start on /fxlms/config (latched; contract.run_config), with
the weight map (`weight_map`) it adds to its adapted weights if it has one.

A managed node (rclpy.lifecycle): a CAN drive follows its states (configure opens the
bus and checks the drive, activate enables it and fades the ripple in, deactivate fades
it out and takes the drive out of operation, cleanup and shutdown leave it idle at zero
and close the bus; ros/torque_sinks.CanDriveSink, drive/lifecycle.py), and the weights
adapt only while the drive applies the ripple. `~/clear_fault` (std_srvs/Trigger)
resets a latched drive fault; `autostart` configures and activates at start. With the
topic sink the states change nothing.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from gear_whine_ros.contract.error_signals import SIGNALS
from gear_whine_ros.contract.run_config import FXLMS_CONFIG, fxlms_settings
from gear_whine_ros.contract.topics import (
    ENCODER,
    FXLMS_COEFFICIENTS,
    FXLMS_WEIGHTS,
    SENSOR_BLOCK,
)
from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.observer import Observer
from gear_whine_ros.control.secondary_path import command_path_mismatch, load_secondary_path
from gear_whine_ros.control.weight_map import load_weight_map
from gear_whine_ros.core.errors import GearWhineError, ParameterError
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.drive.drive_options import DriveOptions
from gear_whine_ros.drive.lifecycle import ACTIVE, INACTIVE, UNCONFIGURED
from gear_whine_ros.physics.motor import HarmonicRipple
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.fxlms_options import FxlmsNodeOptions
from gear_whine_ros.rig.health import (
    ControllerState,
    Health,
    drive_hardware_id,
    drive_health,
    fxlms_health,
)
from gear_whine_ros.rig.transport import (
    COEFFICIENT_COLUMNS,
    ORDER_ROWS,
    SAMPLE_ROWS,
    SENSOR_COLUMNS,
    Transport,
    coefficient_rows,
    tick_stamp,
    weights_due,
)
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.block_wire import BlockWire
from gear_whine_ros.ros.config_publisher import publish_config
from gear_whine_ros.ros.diagnostics import DiagnosticsPublisher
from gear_whine_ros.ros.messages import message_class
from gear_whine_ros.ros.parameters import declare
from gear_whine_ros.ros.realtime import declare_realtime, take_realtime
from gear_whine_ros.ros.runtime import qos, run_node
from gear_whine_ros.ros.torque_sinks import CanDriveSink, TopicSink, TorqueSink, make_sink
from gear_whine_ros.ros.wire import MessageReader

# Where the encoder's gear angle and speed are in a sensor block's rows.
GEAR_ANGLE = SENSOR_COLUMNS.index("position_gear")
GEAR_SPEED = SENSOR_COLUMNS.index("velocity_gear")

PENDING_TICKS = 100  # half-paired ticks kept while waiting for their partner message


@dataclass
class _Tick:
    encoder: tuple[float, float] | None = None  # theta_g, speed_g
    error: float | None = None


class FxlmsNode(LifecycleNode):
    """Encoder + error signal in, torque ripple out, one answer per tick; a managed node
    whose states a CAN drive follows (the module docstring)."""

    def __init__(self, sink: TorqueSink | None = None, **kwargs: object) -> None:
        super().__init__("fxlms_node", **kwargs)
        rig = declare(self, RigParameters)
        config = declare(self, FxlmsConfig)
        self.transport = declare(self, Transport)
        options = declare(self, FxlmsNodeOptions)
        realtime = declare_realtime(self)
        table, observer, autostart = (options.secondary_path, options.observer,
                                      options.autostart)
        self.control_start, self.weights_every = options.control_start, options.weights_every
        self.period = rig.sensor_period
        self.enable_tick = round(self.control_start / self.period)
        path = load_secondary_path(table or secondary_path_file(config.error_signal,
                                                                  self.transport.blocks))
        if table and (message := command_path_mismatch(table, self.transport.blocks)):
            self.get_logger().warning(message)
        start, speeds = rig.at_start.mesh_frequency, rig.profiles.speed.range
        weight_map = load_weight_map(options.weight_map) if options.weight_map else None
        self.controller = FxlmsController(config, path, rig.sensor_period, rig.teeth_gear,
                                          start, speeds, weight_map)
        # Compile (or load) the update before the node appears on the graph (see pid_node).
        warm = FxlmsController(config, path, rig.sensor_period, rig.teeth_gear, start, speeds,
                               weight_map)
        (Observer(warm) if observer else warm).update(0.0, 0.0, 0.0)
        warm.update_block(np.zeros(1), np.zeros(1), np.zeros(1), 1, 1)
        warm.harmonic_ripple(0.0)
        ErrorSource(config.error_signal, rig).of_rows(np.zeros((1, len(SENSOR_COLUMNS) - 1)))
        if observer:
            Observer(warm).update_in_block(0.0, 0.0, 0.0, True)
        self.observer = Observer(self.controller) if observer else None
        drive = declare(self, DriveOptions, prefix="drive.")
        self.weights_pub = self.create_publisher(Float64MultiArray, FXLMS_WEIGHTS.relative,
                                                 qos(FXLMS_WEIGHTS))
        self.config_pub = publish_config(self, FXLMS_CONFIG, fxlms_settings(
            config, path.file, self.transport, self.control_start,
            rig.teeth_gear, rig.teeth_pinion,
            None if weight_map is None else weight_map.to_json()))
        # The recorder's weights: in the coefficients answering each block (the topic
        # sink with blocks), else in a report of them, created before the sink so that
        # the graph sees it as soon as it sees the node's command topic.
        topic_sink = isinstance(sink, TopicSink) if sink is not None else drive.sink == "topic"
        self.report = None
        if not (self.transport.blocks and topic_sink):
            self.report = self.create_publisher(Float64MultiArray, FXLMS_COEFFICIENTS.relative,
                                                qos(FXLMS_COEFFICIENTS))
            self.report_wire = BlockWire(ORDER_ROWS, COEFFICIENT_COLUMNS)
        self.sink = sink if sink is not None else make_sink(
            self, drive, rig.sensor_period, self.transport, activate=False,
            top_speed=rig.profiles.top_motor_speed)
        self.drive = self.sink if isinstance(self.sink, CanDriveSink) else None
        self.drive_id = drive_hardware_id(drive)  # its status's hardware_id: bus, node id
        self.create_service(Trigger, "~/clear_fault", self.on_clear_fault)
        self.pending: dict[int, _Tick] = {}
        self.ticks = 0
        self.bad_messages = 0
        self.reported: tuple[np.ndarray | None, int] = (None, 0)  # weights, bad samples
        self.diagnostics = DiagnosticsPublisher(self, self.health)
        # A CAN drive's ripple goes nowhere until active: the weights hold meanwhile
        # (adapting open loop they would wind up, and fade in saturated).
        self.controller.adapting = self.drive is None
        signal = config.error_signal
        self.block = self.transport.control_block
        if observer:  # a replayed bag: its per-sample topics
            self.subscribe_sample_topics(signal)
        else:
            # Serialized in (read in place): a block costs microseconds.
            self.errors = ErrorSource(signal, rig)  # a row's column, or D's estimate
            self.blocks = BlockWire(SAMPLE_ROWS, SENSOR_COLUMNS)
            self.create_subscription(Float64MultiArray, SENSOR_BLOCK.relative, self.on_block,
                                     qos(SENSOR_BLOCK, realtime.realtime), raw=True)
        self.realtime_refused = take_realtime(self, realtime)  # its threads exist now
        # Last: once configured, a drive must be left by destroy_node.
        if autostart and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    def subscribe_sample_topics(self, signal: str) -> None:
        """The encoder and the error signal's topic, paired by stamp (observer mode)."""
        self.encoder = MessageReader(ENCODER, ("position", "velocity"))
        self.create_subscription(JointState, ENCODER.relative, self.on_encoder, qos(ENCODER),
                                 raw=True)
        if SIGNALS[signal].virtual:
            raise ParameterError(f"observer mode adapts on a recorded error signal; "
                                 f"{signal} is estimated from two topics (run it offline: "
                                 "gear-whine whatif)")
        self.velocity_error = signal == "gear_angular_velocity"  # from the encoder itself
        if not self.velocity_error:
            spec, field = SIGNALS[signal].topic, SIGNALS[signal].field
            self.error = MessageReader(spec, (field,))
            self.create_subscription(message_class(spec.msgtype), spec.relative,
                                     self.on_error_signal, qos(spec), raw=True)

    def on_block(self, data: bytes) -> None:
        """The plant's samples: a block (blocks), or one tick (samples)."""
        rows = self.blocks.decode(data)
        if rows is None or len(rows) != self.block or not np.all(np.isfinite(rows[:, 0])):
            self._report_bad()  # no block of this graph's size: nothing to answer
            return
        first = round(rows[0, 0] / self.period)  # tick index, from 1 as its stamp k T
        theta, speed = rows[:, GEAR_ANGLE], rows[:, GEAR_SPEED]
        error = self.errors.of_rows(rows[:, 1:])  # the time column first
        if not self.transport.blocks:
            self.answer_tick(first, theta[0], speed[0], error[0])
            return
        before = self.controller.invalid_samples
        if self.drive is not None:  # a fault may have latched since the last block
            self.controller.adapting = self.drive.applying()
        self.controller.update_block(theta, speed, error, first, self.enable_tick)
        if self.controller.invalid_samples > before:
            self._report_bad()
        self.answer_block(first, first + len(rows) - 1, float(rows[-1, 0]), theta[-1],
                          speed[-1])

    def answer_block(self, first: int, last: int, time_s: float, angle: float,
                     speed: float) -> None:
        """Blocks: the coefficients after ticks first..last, in force from `time_s`, the
        gear's angle and speed there (the sink's phase reference)."""
        command = self.controller.harmonic_ripple(time_s)
        self.sink.send_harmonic(command, float(angle), self.controller.phase_speed(speed))
        self.ticks += last - first + 1
        self.publish_weights(first, last, command)

    def answer_tick(self, index: int, theta: float, speed: float, error: float) -> None:
        """One tick's update; samples: its ripple, blocks (observer): at a block's end
        the coefficients."""
        self.controller.enabled = index >= self.enable_tick
        if self.drive is not None:  # a fault may have latched since the last tick
            self.controller.adapting = self.drive.applying()
        before = self.controller.invalid_samples
        stamp = tick_stamp(index, self.period)
        end = False  # blocks: the tick ends a block
        if self.observer is None:
            y = self.controller.update(theta, speed, error)
        elif self.transport.blocks:
            end = index % self.transport.block_size == 0
            self.observer.update_in_block(theta, speed, error, end)
        else:
            y, _ = self.observer.update(theta, speed, error)
        if self.controller.invalid_samples > before:
            self._report_bad()
        if not self.transport.blocks:
            self.sink.send(stamp, y)
            self.ticks += 1
            self.publish_weights(index, index, None, stamp)
        elif end:
            self.answer_block(index - self.transport.block_size + 1, index, stamp * 1e-9,
                              theta, speed)

    def on_encoder(self, data: bytes) -> None:
        read = self.encoder.read(data)
        if read is None:
            self._report_bad()  # no readable stamp: no tick to pair it with
            return
        stamp, values = read
        tick = self._tick(stamp)
        tick.encoder = (values[1], values[5])  # the gear's angle and speed
        if self.velocity_error:
            tick.error = values[5]
        self._answer(stamp)

    def on_error_signal(self, data: bytes) -> None:
        read = self.error.read(data)
        if read is None:
            self._report_bad()
            return
        stamp, (value,) = read
        self._tick(stamp).error = value
        self._answer(stamp)

    def _tick(self, stamp: int) -> _Tick:
        if stamp not in self.pending and len(self.pending) >= PENDING_TICKS:
            del self.pending[min(self.pending)]  # a partner that never came
        return self.pending.setdefault(stamp, _Tick())

    def _answer(self, stamp: int) -> None:
        tick = self.pending.get(stamp)
        if tick is None or tick.encoder is None or tick.error is None:
            return
        del self.pending[stamp]
        index = round(stamp * 1e-9 / self.period)  # from 1, as the offline runner counts
        self.answer_tick(index, tick.encoder[0], tick.encoder[1], tick.error)

    def publish_weights(self, first: int, last: int, command: HarmonicRipple | None,
                        stamp: int = 0) -> None:
        """After ticks first..last: the recorder's report, the viewers' weights."""
        if self.report is not None and weights_due(first, last):
            command = command or self.controller.harmonic_ripple(stamp * 1e-9)
            self.report.publish(self.report_wire.encode(coefficient_rows(command)))
        if (weights_due(first, last, self.weights_every)
                and self.weights_pub.get_subscription_count()):
            self.weights_pub.publish(messages.labelled_array(  # the map's included
                self.controller.weight_fields(), self.controller.applied_weights()))

    def health(self) -> list[Health]:
        """/diagnostics: the controller's state since the last report, the drive's."""
        c = self.controller
        bad = c.invalid_samples + self.bad_messages
        previous, bad_before = self.reported
        state = ControllerState(c.enabled, c.adapting, c.diverged, c.holding, c.saturation,
                                c.weights.copy())
        self.reported = (state.weights, bad)
        checks = [fxlms_health(state, previous, bad - bad_before)]
        if self.drive is not None:
            checks.append(drive_health(self.drive.status(), self.drive_id))
        return checks

    # ---------------------------------------------------------------- managed states
    def _drive_step(self, step, target: str) -> TransitionCallbackReturn:
        """A transition's drive step, `step(drive)` (nothing without a CAN drive).

        A step the drive cannot do is said in one line: FAILURE (the node stays where it
        was) unless the drive got to `target` anyway (a deactivate whose last frame went
        unconfirmed), then SUCCESS, so node and drive agree; anything unforeseen is
        ERROR, whose handler leaves the drive cleaned up."""
        if self.drive is None:
            return TransitionCallbackReturn.SUCCESS
        try:
            step(self.drive)
        except GearWhineError as exc:  # DriveError, or a bus that cannot be opened
            self.get_logger().error(f"{exc}")
            reached = self.drive.status().lifecycle == target
            return (TransitionCallbackReturn.SUCCESS if reached
                    else TransitionCallbackReturn.FAILURE)
        except Exception as exc:
            self.get_logger().error(f"drive: {type(exc).__name__}: {exc}")
            return TransitionCallbackReturn.ERROR
        finally:
            self.controller.adapting = self.drive.applying()
        self.get_logger().info(f"drive {self.drive.status().lifecycle}")
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._drive_step(CanDriveSink.configure, INACTIVE)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._drive_step(CanDriveSink.activate, ACTIVE)
        return result if result != TransitionCallbackReturn.SUCCESS else super().on_activate(
            state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._drive_step(CanDriveSink.deactivate, INACTIVE)
        return result if result != TransitionCallbackReturn.SUCCESS else \
            super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._drive_step(CanDriveSink.cleanup, UNCONFIGURED)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._drive_step(CanDriveSink.cleanup, UNCONFIGURED)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        # Whatever failed: the drive at zero torque, idle, the bus closed (unconfigured).
        return self._drive_step(CanDriveSink.cleanup, UNCONFIGURED)

    def on_clear_fault(self, request: Trigger.Request,
                       response: Trigger.Response) -> Trigger.Response:
        """~/clear_fault (std_srvs/Trigger): the drive's fault reset, the ripple fading in
        again when active."""
        if self.drive is None:
            response.success, response.message = False, "no CAN drive (drive.sink: topic)"
            return response
        fault = self.drive.status().fault
        try:
            self.drive.clear_fault()
        except GearWhineError as exc:
            response.success, response.message = False, str(exc)
            return response
        finally:
            self.controller.adapting = self.drive.applying()
        response.success = True
        response.message = (f"cleared: {fault}" if fault else "no fault to clear") + \
            f"; the drive is {self.drive.status().lifecycle}"
        return response

    def _report_bad(self) -> None:
        self.bad_messages += 1
        if self.bad_messages == 1:
            self.get_logger().warning("malformed or non-finite input: weights and output "
                                      "held (reported once)")

    def destroy_node(self) -> None:
        # The last command is zero ripple; a constructor that failed has no sink yet
        # (Kilted's rclpy destroys such a node at shutdown too).
        try:
            if hasattr(self, "sink"):
                self.sink.close()
        finally:
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(FxlmsNode, "fxlms_node", args)


if __name__ == "__main__":
    sys.exit(main())
