"""The rig's closed loop with the FxLMS torque going over CAN to an emulated drive (no ROS).

Per tick: the plant integrates one period under M_d = T_s + u, u being the torque the
*drive* applies; the PID answers T_s, the FxLMS its ripple y; y goes through the
sink (guard, frame encoding) onto python-can's in-process `virtual` bus every
`frame_every` ticks, and the emulated drive decodes it and holds it until the next
frame (its zero-order hold at the bus's frame rate). `quantum` [N m] rounds what the
drive applies, as an integer torque setpoint does (CiA 402: 0x6071 is INT16 per mille
of rated torque, so rated / 1000). With `sink=None` the ideal motor: u = y.

This is the loop of the emulated-rig tests and of `bench/can_drive.py`, one Python step per
tick (the frames are real python-can messages); the node graph runs the same sink.
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.pid import PidGains, PidSpeedController
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.drive.cia402 import Cia402Sink
from gear_whine_ros.drive.emulated_cia402 import EmulatedCia402
from gear_whine_ros.drive.emulated_odrive import EmulatedOdrive
from gear_whine_ros.drive.odrive import OdriveFrames, OdriveSink, load_dbc, open_bus
from gear_whine_ros.drive.ripple_guard import GuardConfig, RippleGuard
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.studies import analysis


@dataclass(frozen=True)
class CanLoopResult:
    time: np.ndarray  # [s] per tick
    theta_gear: np.ndarray  # [rad]
    error: np.ndarray  # the error signal per tick
    commanded: np.ndarray  # [N m] the FxLMS output
    applied: np.ndarray  # [N m] what the drive applied
    frames: int  # torque frames sent
    teeth_gear: int

    def attenuation_db(self, before: tuple[float, float], after: tuple[float, float],
                       orders: tuple[int, ...] = analysis.ORDERS) -> np.ndarray:
        """Change of the error signal at the mesh orders, window `after` against `before`."""
        amps = []
        for lo, hi in (before, after):
            at = (self.time >= lo) & (self.time <= hi)
            amps.append(analysis.order_amplitudes(self.theta_gear[at], self.error[at],
                                                  self.teeth_gear, orders))
        return 20 * np.log10(amps[0] / amps[1])


def run_can_loop(duration: float, controller: str = "B", control_start: float = 0.5,
                 sink: str | None = "odrive", frame_every: int = 1, quantum: float = 0.0,
                 params: RigParameters | None = None, guard: GuardConfig | None = None,
                 node_id: int = 0, rated_torque: float = 100.0) -> CanLoopResult:
    """Run the loop for `duration` s; see the module docstring for sink and frames."""
    params = params or RigParameters()
    if sink not in (None, "odrive", "cia402"):
        raise ParameterError(f"sink {sink!r} is not one of None, 'odrive', 'cia402'")
    if not (isinstance(frame_every, int) and frame_every >= 1):
        raise ParameterError(f"frame_every {frame_every!r} must be an integer >= 1")
    if not (math.isfinite(quantum) and quantum >= 0):
        raise ParameterError(f"quantum {quantum!r} must be >= 0 N m")
    plant = Plant(params)
    pid = PidSpeedController(PidGains(), plant.target_gear_speed, plant.period)
    if params.start == "feedforward":
        pid.preset(plant.static_drive_torque, plant.target_gear_speed)
    signal = CONTROLLERS[controller]
    fxlms = FxlmsController(FxlmsConfig(error_signal=signal),
                            load_secondary_path(secondary_path_file(signal)), plant.period,
                            params.teeth_gear, params.mesh_frequency)
    enable_tick = round(control_start / plant.period)
    ticks = max(1, round(duration / plant.period))
    out = {name: np.zeros(ticks) for name in ("theta", "error", "commanded", "applied")}
    errors = ErrorSource(signal, params)
    now = [0.0]
    buses, drive_sink, drive = [], None, None
    if sink is not None:
        channel = f"gear-whine-{uuid.uuid4()}"  # a bus of this loop's own
        buses = [open_bus("virtual", channel), open_bus("virtual", channel)]
        ripple_guard = RippleGuard(guard or GuardConfig())

    def clock() -> float:
        return now[0]

    frame_period = frame_every * plant.period
    if sink == "odrive":
        frames = OdriveFrames(node_id, load_dbc())
        drive = EmulatedOdrive(buses[1], frames)
        drive_sink = OdriveSink(frames, ripple_guard, clock=clock, frame_period=frame_period)
    elif sink == "cia402":
        drive = EmulatedCia402(buses[1], node_id or 1, rated_torque, clock=clock)
        drive_sink = Cia402Sink(node_id or 1, rated_torque, ripple_guard, clock=clock,
                                frame_period=frame_period)
    try:
        if drive_sink is not None:
            drive.poll(0.0)  # its first cycle: a heartbeat, out of power on
            drive_sink.configure(buses[0])
            drive_sink.activate()
        steady, applied = pid.output, 0.0
        for k in range(ticks):
            now[0] = (k + 1) * plant.period
            row = plant.step_row(steady + applied)
            steady = pid.update(row[kn.O_VEL])
            fxlms.enabled = k + 1 >= enable_tick
            error = float(errors.of_rows(row[None, :])[0])
            y = fxlms.update(row[kn.O_POS + 1], row[kn.O_VEL + 1], error)
            if drive_sink is None:
                applied = y
            else:
                drive_sink.send(k + 1, y)
                if k % frame_every == 0:
                    drive_sink.service()
                    if sink == "cia402" and not drive.wait_for(drive_sink.rpdos_sent):
                        raise RuntimeError("the emulated CiA 402 drive did not answer")
                    drive.poll(now[0])
                applied = drive.torque(now[0])
            if quantum > 0:
                applied = quantum * round(applied / quantum)
            out["theta"][k], out["error"][k] = row[kn.O_POS + 1], error
            out["commanded"][k], out["applied"][k] = y, applied
        sent = drive_sink.sent if drive_sink is not None else 0  # the run's, not the fade's
    finally:
        if drive_sink is not None:
            drive_sink.cleanup()
        if sink == "cia402" and drive is not None:
            drive.close()
        for bus in buses:
            bus.shutdown()
    return CanLoopResult(np.arange(1, ticks + 1) * plant.period, out["theta"], out["error"],
                         out["commanded"], out["applied"], sent, params.teeth_gear)
