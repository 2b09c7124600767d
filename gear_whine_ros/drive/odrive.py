"""ODrive CANSimple over python-can: the frames (from the repo's DBC), the torque sink, and
an emulated ODrive for tests and demos (no ROS).

Frames are described by `config/can/odrive_cansimple.dbc` (cantools), for node id 0;
a node's CAN id is node_id << 5 | cmd_id. The sink puts the axis in torque control,
clears its errors and requests CLOSED_LOOP_CONTROL at start, sends `Set_Input_Torque`
(float32 N m) for every command through a RippleGuard, watches the heartbeats (an
error, leaving closed loop, none for HEARTBEAT_TIMEOUT, a failing bus: a latched
fault, the ripple faded), and at close sends zero torque, then IDLE. The
emulated drive is what the far side of the bus does with those frames, including the
ODrive's own watchdog (no torque frame within its timeout: zero torque, as the
firmware's axis watchdog would).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import can
import cantools

from gear_whine_ros.drive.drive_command import DriveCommand
from gear_whine_ros.drive.ripple_guard import RippleGuard
from gear_whine_ros.errors import InputFileError, ParameterError
from gear_whine_ros.physics.motor import HarmonicRipple
from gear_whine_ros.resources import config_dir

DBC = config_dir() / "can" / "odrive_cansimple.dbc"  # in the checkout, or share/ installed
NODE_IDS = range(0, 64)  # 6 bits of the CAN id
AXIS_IDLE, AXIS_CLOSED_LOOP = 1, 8
TORQUE_CONTROL, PASSTHROUGH = 1, 1
# [s] without a heartbeat the drive is lost: five of ODrive's default 100 ms periods
# (axis.config.can.heartbeat_ms), so one late or lost frame is no fault.
HEARTBEAT_TIMEOUT = 0.5


def load_dbc(path: str | Path = DBC) -> cantools.database.can.Database:
    """The DBC, or an InputFileError naming the file."""
    path = Path(path)
    try:
        db = cantools.database.load_file(str(path))
    except FileNotFoundError:
        raise InputFileError(f"DBC file not found: {path}") from None
    except Exception as exc:  # cantools' parse errors: the file is not a usable DBC
        raise InputFileError(f"DBC file {path}: {' '.join(str(exc).split())}") from None
    for name in ("Set_Input_Torque", "Set_Axis_State", "Set_Controller_Mode", "Heartbeat",
                 "Clear_Errors"):
        try:
            db.get_message_by_name(name)
        except KeyError:
            raise InputFileError(f"DBC file {path}: no message {name}") from None
    return db


@dataclass(frozen=True)
class OdriveFrames:
    """Encoding and decoding the CANSimple frames of one node."""

    node_id: int
    db: cantools.database.can.Database

    def __post_init__(self) -> None:
        if not (isinstance(self.node_id, int) and self.node_id in NODE_IDS):
            raise ParameterError(f"ODrive node id {self.node_id!r} is outside 0-63")

    def frame(self, name: str, **signals: float) -> can.Message:
        message = self.db.get_message_by_name(name)
        return can.Message(arbitration_id=self.node_id << 5 | message.frame_id,
                           data=message.encode(signals), is_extended_id=False)

    def decode(self, msg: can.Message) -> tuple[str, dict] | None:
        """(message name, signals) of a frame for this node, else None."""
        if msg.is_extended_id or msg.arbitration_id >> 5 != self.node_id:
            return None
        try:
            message = self.db.get_message_by_frame_id(msg.arbitration_id & 0x1F)
            return message.name, message.decode(bytes(msg.data), decode_choices=False)
        except (KeyError, ValueError, cantools.database.errors.DecodeError):
            return None


def open_bus(interface: str, channel: str, **kwargs: object) -> can.BusABC:
    """A python-can bus, or a ParameterError saying why not (unknown interface, ...)."""
    if interface not in can.interfaces.VALID_INTERFACES:
        raise ParameterError(f"CAN interface {interface!r} is not one of python-can's "
                             f"({', '.join(sorted(can.interfaces.VALID_INTERFACES))})")
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError) as exc:
        raise ParameterError(f"cannot open CAN bus {interface}:{channel}: "
                             f"{' '.join(str(exc).split())}") from None


class EmulatedOdrive:
    """The drive's side of the bus: decodes frames as an ODrive would, holds the torque.

    `poll()` takes every frame that has arrived; `torque(now)` is what the motor applies
    (zero unless CLOSED_LOOP_CONTROL in torque mode and a torque frame came within the
    watchdog timeout). Torques arrive as float32: what the frame carries, not the float.
    """

    HEARTBEAT_PERIOD = 0.1  # [s] the firmware's default heartbeat rate is 10 Hz

    def __init__(self, bus: can.BusABC, frames: OdriveFrames, watchdog: float = 0.05) -> None:
        self.bus, self.frames, self.watchdog = bus, frames, watchdog
        self.axis_state = AXIS_IDLE
        self.axis_error = 0
        self.control_mode = 0
        self.setpoint = 0.0
        self.setpoint_at = -math.inf
        self.frames_received = 0
        self.heartbeat_at = -math.inf

    def poll(self, now: float) -> None:
        self._receive(now)
        if now - self.heartbeat_at >= self.HEARTBEAT_PERIOD:
            self.heartbeat_at = now
            self.heartbeat()

    def _receive(self, now: float) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            got = self.frames.decode(msg)
            if got is None:
                continue
            self.frames_received += 1
            name, signals = got
            if name == "Set_Axis_State":
                self.axis_state = int(signals["Axis_Requested_State"])
            elif name == "Set_Controller_Mode":
                self.control_mode = int(signals["Control_Mode"])
            elif name == "Clear_Errors":
                self.axis_error = 0
            elif name == "Set_Input_Torque" and math.isfinite(signals["Input_Torque"]):
                self.setpoint, self.setpoint_at = float(signals["Input_Torque"]), now

    def torque(self, now: float) -> float:
        active = (self.axis_state == AXIS_CLOSED_LOOP and self.control_mode == TORQUE_CONTROL
                  and now - self.setpoint_at <= self.watchdog)
        return self.setpoint if active else 0.0

    def heartbeat(self) -> None:
        self.bus.send(self.frames.frame("Heartbeat", Axis_Error=self.axis_error,
                                        Axis_State=self.axis_state,
                                        Procedure_Result=0, Trajectory_Done_Flag=0))


class OdriveSink:
    """The FxLMS torque sink for an ODrive: commands in, guarded CANSimple frames out.

    `send(stamp_ns, torque)` takes a controller command (fresh inputs behind it),
    `send_harmonic(ripple, angle, speed)` harmonic coefficients (drive.drive_command);
    `service(now)` sends one `Set_Input_Torque` frame with the guarded command and is
    called at the bus's frame rate by the node's timer (the drive's watchdog wants a
    steady stream, and the guard must fade out even when no command comes). `close()`
    sends zero torque, then IDLE.
    """

    def __init__(self, bus: can.BusABC, frames: OdriveFrames, guard: RippleGuard,
                 clock=time.monotonic, frame_period: float = 1e-4) -> None:
        self.bus, self.frames, self.guard, self.clock = bus, frames, guard, clock
        self.command = DriveCommand(frame_period)
        self.sent = 0
        self.closed = False
        self.fault: str | None = None  # what the drive's heartbeat reported, once wrong
        self.closed_loop_seen = False
        self.heartbeat_at = clock()  # [s] the latest heartbeat (from the start until one)
        # Errors cleared before closed loop: a drive that stopped on an error (or was
        # power-cycled with one latched) refuses CLOSED_LOOP_CONTROL until then.
        bus.send(frames.frame("Set_Controller_Mode", Control_Mode=TORQUE_CONTROL,
                              Input_Mode=PASSTHROUGH))
        bus.send(frames.frame("Set_Input_Torque", Input_Torque=0.0))
        bus.send(frames.frame("Clear_Errors", Identify=0))
        bus.send(frames.frame("Set_Axis_State", Axis_Requested_State=AXIS_CLOSED_LOOP))

    def send(self, stamp_ns: int, torque: float) -> None:
        self.command.torque(torque)
        self.guard.feed(self.clock())

    def send_harmonic(self, ripple: HarmonicRipple, angle: float, speed: float) -> None:
        now = self.clock()
        self.command.harmonic(ripple, angle, speed, now)
        self.guard.feed(now)

    def watch_heartbeat(self, now: float) -> None:
        """Read the drive's heartbeats: an axis error, the axis leaving closed loop once
        in it, or no heartbeat for HEARTBEAT_TIMEOUT is a fault; the ripple then fades
        out (the guard is disabled) and `fault` says why (the node reports it)."""
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            got = self.frames.decode(msg)
            if got is None or got[0] != "Heartbeat" or self.fault is not None:
                continue
            self.heartbeat_at = now
            error, state = int(got[1]["Axis_Error"]), int(got[1]["Axis_State"])
            self.closed_loop_seen |= state == AXIS_CLOSED_LOOP  # it may take a while to get there
            if error or (self.closed_loop_seen and state != AXIS_CLOSED_LOOP):
                self._fault(f"axis error 0x{error:x}, axis state {state}")
        if self.fault is None and now - self.heartbeat_at > HEARTBEAT_TIMEOUT:
            self._fault(f"no heartbeat for {now - self.heartbeat_at:.2f} s "
                        f"(> {HEARTBEAT_TIMEOUT:g} s)")

    def _fault(self, why: str) -> None:
        self.fault = f"ODrive node {self.frames.node_id}: {why}"
        self.guard.set_enabled(False)

    def service(self, now: float | None = None) -> float:
        """Send the frame of `now` [s]; returns the torque it carries [N m]."""
        if self.closed:
            return 0.0
        now = self.clock() if now is None else now
        try:
            self.watch_heartbeat(now)
            value = self.guard.command(now, self.command.at(now))
            self.bus.send(self.frames.frame("Set_Input_Torque", Input_Torque=value))
        except can.CanError as exc:  # bus off, buffer full: the drive's watchdog zeroes it
            if self.fault is None:
                self._fault(f"CAN bus failed: {' '.join(str(exc).split())}")
            return 0.0
        self.sent += 1
        return value

    def close(self) -> None:
        """Zero torque, then IDLE: the drive ends at zero ripple (also after an error)."""
        if self.closed:
            return
        self.closed = True
        self.guard.zero()
        try:
            self.bus.send(self.frames.frame("Set_Input_Torque", Input_Torque=0.0))
            self.bus.send(self.frames.frame("Set_Axis_State", Axis_Requested_State=AXIS_IDLE))
        except can.CanError:
            pass  # the bus is gone: the drive's own watchdog zeroes the torque
