"""What a drive's next frame carries: the controller's latest command (no ROS).

With samples transport the FxLMS sends a torque per tick and a frame carries the
latest. With blocks it sends harmonic coefficients once per block, and a frame carries
the ripple they describe at the frame's own time: the phase joint's angle extrapolated
from the last sample (angle + speed * elapsed), taken at the middle of the frame's
hold (the drive holds a frame's torque until the next one), so the hold adds no delay.
The frame rate is then set by the bus, not by the sample rate.

A new set of coefficients does not step the torque: the frames ramp the coefficients
from those in force when it arrives to the new ones across the interval the last set
came after (one control period; at most MAX_RAMP), as the plant's motor ramps them
across a block (physics/kernel.run_block). Stepped once per block, the coefficients
would put tones at the orders +- the block rate into the ripple.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gear_whine_ros.physics.motor import HarmonicRipple, carried_weights, harmonic_value

MAX_RAMP = 0.05  # [s] a set after a longer silence ramps over this (the stale bound)


class DriveCommand:
    """The latest command; `at(now)` is the torque of a frame sent at `now` [s]."""

    def __init__(self, frame_period: float) -> None:
        if not frame_period > 0:
            raise ValueError(f"frame period {frame_period!r} must be > 0 s")
        self.frame_period = frame_period
        self.value: float | None = None
        self.ripple: HarmonicRipple | None = None
        self.start: np.ndarray | None = None  # the coefficients the ramp starts from
        self.ramp = 0.0  # [s]
        self.angle = self.speed = self.since = 0.0

    def torque(self, value: float) -> None:
        """A torque command [N m] (samples transport)."""
        self.value, self.ripple = value, None

    def harmonic(self, ripple: HarmonicRipple, angle: float, speed: float,
                 now: float) -> None:
        """Coefficients, with the phase joint's angle [rad] and speed [rad/s] of the
        sample they answer, taken as holding at `now` [s] of the frames' clock; the
        frames ramp to them from the coefficients in force at `now`."""
        was = self.ripple
        carried = None if was is None else carried_weights(was, self._weights(now), ripple)
        if carried is not None:
            self.start = carried
            self.ramp = min(max(now - self.since, 0.0), MAX_RAMP)
        else:  # a first set, or another layout: the ripple rises from zero
            self.start = np.zeros(len(ripple.weights))
            self.ramp = self.frame_period
        self.ripple, self.value = ripple, None
        self.angle, self.speed, self.since = angle, speed, now

    def _weights(self, now: float) -> np.ndarray:
        """The coefficients in force at `now` [s] (the ramp's progress)."""
        done = 1.0 if self.ramp <= 0 else min(max((now - self.since) / self.ramp, 0.0), 1.0)
        return self.start + done * (self.ripple.weights - self.start)

    def at(self, now: float) -> float | None:
        """The torque [N m] of a frame sent at `now` [s]; None before any command."""
        if self.ripple is None:
            return self.value
        middle = now + 0.5 * self.frame_period
        ramped = dataclasses.replace(self.ripple, weights=self._weights(middle))
        return harmonic_value(ramped, self.angle + self.speed * (middle - self.since))
