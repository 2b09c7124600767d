"""The lifecycle of a drive sink, shaped as a ROS 2 managed node's (no ROS).

    unconfigured --configure(bus)--> inactive --activate()--> active
    active --deactivate()--> inactive --cleanup()--> unconfigured

`configure` opens the bus and checks the drive (it answers; a fault it reports is
latched); `activate` enables it and the guard fades the ripple in; `deactivate` fades
the ripple out to zero, then takes the drive out of operation; `cleanup` works from
any state (a shutdown): zero torque, the drive idle, the bus shut down. A step that
cannot complete raises a DriveError saying which step and why, and leaves the sink in
the state it was in: a failed configure has shut the bus down; a failed deactivate has
faded the ripple out (inactive then); a failed clear_fault while active is latched.

A fault (the drive's, or its heartbeat lost, or the bus failing) latches: the guard
fades the ripple to zero and it stays there until `clear_fault()` (the drive's own
reset), `activate()` from inactive, or `cleanup()` then `configure()`.

`service(now)` is the sink's cycle: the owner calls it at the frame rate from
configure to cleanup (inactive: heartbeats and watching only; active: a torque frame
each).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from gear_whine_ros.core.errors import GearWhineError
from gear_whine_ros.drive.bus_load import Traffic, bus_load
from gear_whine_ros.drive.drive_command import DriveCommand
from gear_whine_ros.drive.ripple_guard import RippleGuard
from gear_whine_ros.physics.motor import HarmonicRipple

UNCONFIGURED, INACTIVE, ACTIVE = "unconfigured", "inactive", "active"


class DriveError(GearWhineError, RuntimeError):
    """A lifecycle step could not complete: the drive did not answer or refused."""

    exit_code = 1


@dataclass(frozen=True)
class DriveStatus:
    """A sink's diagnostics (ROS-free: the node turns it into a DiagnosticStatus)."""

    lifecycle: str  # unconfigured, inactive, active
    drive_state: str  # the drive's own: ODrive axis state, CiA 402 state
    fault: str | None  # the latched fault
    heartbeat_age: float  # [s] since the drive's last heartbeat (or configure, before one)
    heartbeat_timeout: float  # [s] without one, the drive counts as lost
    frames_sent: int  # torque frames
    bus_load: float  # share of the bitrate this configuration's frames use at worst
    last_torque: float  # [N m] the last torque frame's


class SinkLifecycle:
    """What both sinks share: the latest command, the guard, the state, the fault."""

    heartbeat_timeout = math.inf  # [s] each sink's: no drive heartbeat this long is a fault

    def __init__(self, guard: RippleGuard, clock, frame_period: float,
                 traffic: tuple[Traffic, ...], bitrate: float) -> None:
        self.guard, self.clock = guard, clock
        self.frame_period = frame_period
        self.command = DriveCommand(frame_period)
        self.traffic, self.bitrate = traffic, bitrate
        self.lifecycle = UNCONFIGURED
        self.fault: str | None = None
        self.enabled = True  # the operator's run-time switch (drive.enabled)
        self.sent = 0  # torque frames
        self.last_torque = 0.0
        self.guard.set_enabled(False)

    def send(self, stamp_ns: int, torque: float) -> None:
        self.command.torque(torque)
        self.guard.feed(self.clock())

    def send_harmonic(self, ripple: HarmonicRipple, angle: float, speed: float) -> None:
        now = self.clock()
        self.command.harmonic(ripple, angle, speed, now)
        self.guard.feed(now)

    def set_enabled(self, on: bool) -> None:
        """The operator's enable: the ripple fades in or out (while active, no fault)."""
        self.enabled = bool(on)
        self._update_guard()

    def _update_guard(self) -> None:
        self.guard.set_enabled(self.enabled and self.fault is None
                               and self.lifecycle == ACTIVE)

    def _latch(self, why: str) -> None:
        """A fault: kept (the first one says why) and the ripple fades out."""
        if self.fault is None:
            self.fault = why
        self._update_guard()

    def _require(self, step: str, *states: str) -> None:
        if self.lifecycle not in states:
            raise DriveError(f"{step}: the sink is {self.lifecycle}, not "
                             f"{' or '.join(states)}")

    def _start_active(self) -> None:
        """Active: the guard fades the ripple in (from zero after a deactivate or a
        cleanup; after a fault cleared, from where its fade out had got to)."""
        self.lifecycle = ACTIVE
        self._update_guard()

    def _fade_out(self) -> None:
        """Frames with the guard off until the ripple is exactly zero (fade_time and two
        frames at most), paced at the frame period of wall time: the drive holds each."""
        self.guard.set_enabled(False)
        start, wall = self.clock(), time.monotonic()
        frames = math.ceil(self.guard.config.fade_time / self.frame_period) + 2
        for k in range(frames):
            delay = wall + k * self.frame_period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if self.service(start + k * self.frame_period) == 0.0 and self.guard.gain == 0.0:
                return

    def service(self, now: float | None = None) -> float:
        raise NotImplementedError

    def cleanup(self) -> None:
        raise NotImplementedError

    def _leave(self) -> bool:
        """The start of a cleanup: the ripple zero at once, unconfigured; False if it
        was unconfigured already (nothing to send, no bus)."""
        if self.lifecycle == UNCONFIGURED:
            return False
        self.guard.zero()
        self.lifecycle = UNCONFIGURED
        self._update_guard()
        return True

    def close(self) -> None:
        """The TorqueSink's end: cleanup from whatever state."""
        self.cleanup()

    def _status(self, drive_state: str, heartbeat_age: float) -> DriveStatus:
        return DriveStatus(self.lifecycle, drive_state, self.fault, heartbeat_age,
                           self.heartbeat_timeout, self.sent,
                           bus_load(self.traffic, self.bitrate), self.last_torque)
