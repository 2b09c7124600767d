"""An emulated ODrive for tests and demos (no ROS): what the far side of the bus does with
the CANSimple frames of drive/odrive.py.

It holds the last torque frame, applies it only in CLOSED_LOOP_CONTROL and torque
control, and applies zero when no torque frame came within its watchdog timeout (as the
firmware's axis watchdog would). An axis error (`fail`) disarms the axis to IDLE, and
CLOSED_LOOP_CONTROL is refused while an error is latched, until Clear_Errors, as the
firmware does. A heartbeat goes out every HEARTBEAT_PERIOD of `poll` time.
"""

from __future__ import annotations

import math

import can

from gear_whine_ros.drive.odrive import (
    AXIS_CLOSED_LOOP,
    AXIS_IDLE,
    TORQUE_CONTROL,
    OdriveFrames,
)


class EmulatedOdrive:
    """The drive's side of the bus: decodes frames as an ODrive would, holds the torque.

    `poll(now)` takes every frame that has arrived and sends the heartbeat when due;
    `torque(now)` is what the motor applies. Torques arrive as float32: what the frame
    carries, not the float.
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

    def fail(self, error: int) -> None:
        """An axis error (a bit of ODrive's AxisError): the axis disarms to IDLE."""
        self.axis_error |= error
        self.axis_state = AXIS_IDLE

    def _receive(self, now: float) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            got = self.frames.decode(msg)
            if got is None:
                continue
            self.frames_received += 1
            name, signals = got
            if name == "Set_Axis_State":
                wanted = int(signals["Axis_Requested_State"])
                if not (wanted == AXIS_CLOSED_LOOP and self.axis_error):
                    self.axis_state = wanted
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
