"""ODrive CANSimple over python-can: the frames (from the repo's DBC) and the torque sink
(no ROS; the emulated ODrive is drive/emulated_odrive.py).

Frames are described by `config/can/odrive_cansimple.dbc` (cantools), for node id 0;
a node's CAN id is node_id << 5 | cmd_id. The sink's lifecycle (drive/lifecycle.py):

* configure(bus): a heartbeat of the node within HEARTBEAT_TIMEOUT (else DriveError);
  an axis error in it is latched (a previous run's, e.g. its watchdog's); sends nothing;
* activate(): Set_Controller_Mode torque/passthrough, a zero torque, Clear_Errors, then
  Set_Axis_State CLOSED_LOOP_CONTROL (the axis refuses closed loop with an error
  latched); the heartbeats must show closed loop within HEARTBEAT_TIMEOUT;
* service(now): in active, one `Set_Input_Torque` (float32 N m) through the
  RippleGuard; always, the heartbeats watched: an axis error, leaving closed loop,
  none for HEARTBEAT_TIMEOUT, a failing bus are a latched fault and the ripple fades;
* deactivate(): torque frames fading to zero, then Set_Axis_State IDLE;
* cleanup(): zero torque, IDLE, the bus shut down (from any state);
* clear_fault(): Clear_Errors (and CLOSED_LOOP_CONTROL again while active).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import can
import cantools

from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.core.resources import config_dir
from gear_whine_ros.drive.bus_load import drive_traffic
from gear_whine_ros.drive.drive_options import check_interface
from gear_whine_ros.drive.lifecycle import (
    ACTIVE,
    INACTIVE,
    UNCONFIGURED,
    DriveError,
    DriveStatus,
    SinkLifecycle,
)
from gear_whine_ros.drive.ripple_guard import RippleGuard

DBC = config_dir() / "can" / "odrive_cansimple.dbc"  # in the checkout, or share/ installed
NODE_IDS = range(0, 64)  # 6 bits of the CAN id
AXIS_IDLE, AXIS_CLOSED_LOOP = 1, 8
AXIS_STATES = {0: "UNDEFINED", 1: "IDLE", 8: "CLOSED_LOOP_CONTROL"}  # the DBC's choices
TORQUE_CONTROL, PASSTHROUGH = 1, 1
# [s] without a heartbeat the drive is lost: five of ODrive's default 100 ms periods
# (axis.config.can.heartbeat_ms), so one late or lost frame is no fault.
HEARTBEAT_TIMEOUT = 0.5
_BUS_ERRORS = (can.CanError, OSError)  # bus off, buffer full, interface gone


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
    check_interface(interface)
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError) as exc:
        raise ParameterError(f"cannot open CAN bus {interface}:{channel}: "
                             f"{' '.join(str(exc).split())}") from None


class OdriveSink(SinkLifecycle):
    """The FxLMS torque sink for an ODrive: commands in, guarded CANSimple frames out.

    `send(stamp_ns, torque)` takes a controller command (fresh inputs behind it),
    `send_harmonic(ripple, angle, speed)` harmonic coefficients (drive.drive_command);
    `service(now)` is called at the frame rate by the node's timer (the drive's
    watchdog wants a steady stream, and the guard must fade out even when no command
    comes). The lifecycle steps: the module doc.
    """

    heartbeat_timeout = HEARTBEAT_TIMEOUT

    def __init__(self, frames: OdriveFrames, guard: RippleGuard, clock=time.monotonic,
                 frame_period: float = 1e-4, bitrate: float = 1.0e6) -> None:
        super().__init__(guard, clock, frame_period,
                         drive_traffic("odrive", 1.0 / frame_period), bitrate)
        self.frames = frames
        self.bus: can.BusABC | None = None
        self.heartbeat_at = -math.inf  # [s] the latest heartbeat
        self.axis_state: int | None = None  # as the latest heartbeat said
        self.closed_loop_seen = False
        self.activated_at = 0.0

    @property
    def name(self) -> str:
        return f"ODrive node {self.frames.node_id}"

    def configure(self, bus: can.BusABC, timeout: float = HEARTBEAT_TIMEOUT) -> None:
        """Take the bus and wait for the drive's heartbeat (wall time, `timeout` [s])."""
        self._require("configure", UNCONFIGURED)
        deadline = time.monotonic() + timeout
        beat = None
        try:
            while beat is None and (left := deadline - time.monotonic()) > 0:
                msg = bus.recv(timeout=left)
                got = self.frames.decode(msg) if msg is not None else None
                if got is not None and got[0] == "Heartbeat":
                    beat = got[1]
        except _BUS_ERRORS as exc:
            bus.shutdown()
            raise DriveError(f"configure: {self.name}: CAN bus failed: "
                             f"{' '.join(str(exc).split())}") from None
        if beat is None:
            bus.shutdown()
            raise DriveError(f"configure: no heartbeat from {self.name} within {timeout:g} s")
        self.bus, self.lifecycle, self.fault = bus, INACTIVE, None
        self.heartbeat_at = self.clock()
        self._read_heartbeat(beat)

    def activate(self) -> None:
        """Torque control, errors cleared, CLOSED_LOOP_CONTROL; the ripple fades in."""
        self._require("activate", INACTIVE)
        self.fault = None
        self._enable("activate")
        self._start_active()

    def _enable(self, step: str) -> None:
        # Errors cleared before closed loop: a drive that stopped on an error (or was
        # power-cycled with one latched) refuses CLOSED_LOOP_CONTROL until then.
        try:
            self.bus.send(self.frames.frame("Set_Controller_Mode", Control_Mode=TORQUE_CONTROL,
                                            Input_Mode=PASSTHROUGH))
            self.bus.send(self.frames.frame("Set_Input_Torque", Input_Torque=0.0))
            self.bus.send(self.frames.frame("Clear_Errors", Identify=0))
            self.bus.send(self.frames.frame("Set_Axis_State",
                                            Axis_Requested_State=AXIS_CLOSED_LOOP))
        except _BUS_ERRORS as exc:
            raise DriveError(f"{step}: {self.name}: CAN bus failed: "
                             f"{' '.join(str(exc).split())}") from None
        self.closed_loop_seen = False
        self.activated_at = self.clock()

    def deactivate(self) -> None:
        """The ripple faded out to zero, then IDLE."""
        self._require("deactivate", ACTIVE)
        self._fade_out()
        self.lifecycle = INACTIVE
        self._update_guard()
        self._send_quietly(("Set_Axis_State", {"Axis_Requested_State": AXIS_IDLE}))

    def clear_fault(self) -> None:
        """Clear_Errors and the latched fault; while active, closed loop again."""
        self._require("clear_fault", INACTIVE, ACTIVE)
        self.fault = None
        if self.lifecycle == ACTIVE:
            try:
                self._enable("clear_fault")
            except DriveError as exc:
                self._latch(str(exc))
                raise
            self._start_active()
        else:
            try:
                self.bus.send(self.frames.frame("Clear_Errors", Identify=0))
            except _BUS_ERRORS as exc:
                raise DriveError(f"clear_fault: {self.name}: CAN bus failed: "
                                 f"{' '.join(str(exc).split())}") from None

    def cleanup(self) -> None:
        """Zero torque, then IDLE: the drive ends at zero ripple (also after an error)."""
        if not self._leave():
            return
        self._send_quietly(("Set_Input_Torque", {"Input_Torque": 0.0}),
                           ("Set_Axis_State", {"Axis_Requested_State": AXIS_IDLE}))
        self.bus.shutdown()
        self.bus = None

    def _send_quietly(self, *frames: tuple[str, dict]) -> None:
        try:
            for name, signals in frames:
                self.bus.send(self.frames.frame(name, **signals))
        except _BUS_ERRORS:
            pass  # the bus is gone: the drive's own watchdog zeroes the torque

    def _read_heartbeat(self, signals: dict) -> None:
        error, state = int(signals["Axis_Error"]), int(signals["Axis_State"])
        self.axis_state = state
        if error:
            self._latch(f"{self.name}: axis error 0x{error:x}, axis state {state}")
        if self.lifecycle != ACTIVE:
            return
        self.closed_loop_seen |= state == AXIS_CLOSED_LOOP  # it may take a while to get there
        if self.closed_loop_seen and state != AXIS_CLOSED_LOOP:
            self._latch(f"{self.name}: left CLOSED_LOOP_CONTROL, axis state {state}")

    def watch_heartbeat(self, now: float) -> None:
        """Read the drive's heartbeats: an axis error, the axis leaving closed loop once
        in it (or not there within HEARTBEAT_TIMEOUT of activate), or no heartbeat for
        HEARTBEAT_TIMEOUT is a fault; the ripple then fades out and `fault` says why."""
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            got = self.frames.decode(msg)
            if got is None or got[0] != "Heartbeat":
                continue
            self.heartbeat_at = now
            self._read_heartbeat(got[1])
        if now - self.heartbeat_at > HEARTBEAT_TIMEOUT:
            self._latch(f"{self.name}: no heartbeat for {now - self.heartbeat_at:.2f} s "
                        f"(> {HEARTBEAT_TIMEOUT:g} s)")
        if (self.lifecycle == ACTIVE and not self.closed_loop_seen
                and now - self.activated_at > HEARTBEAT_TIMEOUT):
            self._latch(f"{self.name}: not in CLOSED_LOOP_CONTROL {HEARTBEAT_TIMEOUT:g} s "
                        f"after activate (axis state {self.axis_state})")

    def service(self, now: float | None = None) -> float:
        """The cycle at `now` [s]: the heartbeats read; while active, the torque frame
        sent. Returns the torque it carries [N m] (0 without one)."""
        if self.lifecycle == UNCONFIGURED:
            return 0.0
        now = self.clock() if now is None else now
        try:
            self.watch_heartbeat(now)
            if self.lifecycle != ACTIVE:
                return 0.0
            value = self.guard.command(now, self.command.at(now))
            self.bus.send(self.frames.frame("Set_Input_Torque", Input_Torque=value))
        except _BUS_ERRORS as exc:  # the drive's watchdog zeroes the torque
            self._latch(f"{self.name}: CAN bus failed: {' '.join(str(exc).split())}")
            return 0.0
        self.sent += 1
        self.last_torque = value
        return value

    def status(self) -> DriveStatus:
        state = AXIS_STATES.get(self.axis_state, f"axis state {self.axis_state}") \
            if self.axis_state is not None else "unknown"
        return self._status(state, self.clock() - self.heartbeat_at)
