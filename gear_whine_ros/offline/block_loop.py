"""The closed loop in block transport (no ROS): plant, PID and FxLMS, block by block.

Each step is one block of `block_size` sensor periods, with the calls the nodes of a
lock-step graph make, in their order (transport.py):

1. the plant integrates the block under the commands answering the previous block:
   T_s held, the ripple synthesised at every physics step from the FxLMS's harmonic
   coefficients (Plant.step_block);
2. the PID answers once, from the block's drive speeds (its period is the block's);
3. the FxLMS adapts on every sample of the block and answers with its weights as
   harmonic coefficients, in force from the block's last sample on.

So the offline runner and the node graph compute the same samples from the same calls.
The first block runs under the PID's preset torque and no ripple. With profiles
(physics.profiles) the block runs under the load torque of its start, and the PID
answers with the set point of its end.
"""

from __future__ import annotations

import numpy as np

from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import FxlmsController
from gear_whine_ros.control.pid import PidSpeedController
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.motor import HarmonicRipple, MotorCommand
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.physics.profiles import ProfileSchedule


class BlockLoop:
    """Plant + PID (+ FxLMS) stepped one block at a time (see the module docstring)."""

    def __init__(self, plant: Plant, pid: PidSpeedController, block_size: int,
                 fxlms: FxlmsController | None = None, enable_tick: int = 2**62,
                 schedule: ProfileSchedule | None = None) -> None:
        if block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {block_size}")
        self.plant = plant
        self.pid = pid
        self.fxlms = fxlms
        self.block_size = block_size
        self.enable_tick = enable_tick
        self.errors = ErrorSource(fxlms.config.error_signal, plant.params) if fxlms else None
        self.command = MotorCommand(pid.output)
        self.ripple: HarmonicRipple | None = None
        self.schedule = schedule if schedule is not None and not schedule.constant else None

    def step(self, extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One block: (rows, applied) as Plant.step_block returns them."""
        first = self.plant.ticks + 1  # tick index of the block's first sample
        if self.schedule is not None:
            self.plant.set_load_torque(float(self.schedule.load_torque(self.plant.time)))
        rows, applied = self.plant.step_block(self.block_size, self.command, extra)
        if self.schedule is not None:  # the next block starts at this block's end
            self.pid.set_setpoint(float(self.schedule.gear_speed(self.plant.time)))
            if (ahead := self.schedule.feedforward(self.plant.time)) is not None:
                self.pid.set_feedforward(float(ahead))
        steady = self.pid.update_block(rows[:, kn.O_VEL])
        if self.fxlms is not None and self.errors is not None:
            self.fxlms.update_block(rows[:, kn.O_POS + 1], rows[:, kn.O_VEL + 1],
                                    self.errors.of_rows(rows), first, self.enable_tick)
            self.ripple = self.fxlms.harmonic_ripple(self.plant.time)
        self.command = MotorCommand(steady, self.ripple)
        return rows, applied

    def applied_now(self) -> tuple[float, float, float]:
        """(T_s, u, M_d) the latest commands apply from the current instant on."""
        return self.plant.applied_now(self.command)
