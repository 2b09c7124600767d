"""What a drive's next frame carries: the controller's latest command (no ROS).

With samples transport the FxLMS sends a torque per tick and a frame carries the
latest. With blocks it sends harmonic coefficients once per block, and a frame carries
the ripple they describe at the frame's own time: the phase joint's angle extrapolated
from the last sample (angle + speed * elapsed), taken at the middle of the frame's
hold (the drive holds a frame's torque until the next one), so the hold adds no delay.
The frame rate is then set by the bus, not by the sample rate.
"""

from __future__ import annotations

from gear_whine_ros.physics.motor import HarmonicRipple, harmonic_value


class DriveCommand:
    """The latest command; `at(now)` is the torque of a frame sent at `now` [s]."""

    def __init__(self, frame_period: float) -> None:
        if not frame_period > 0:
            raise ValueError(f"frame period {frame_period!r} must be > 0 s")
        self.frame_period = frame_period
        self.value: float | None = None
        self.ripple: HarmonicRipple | None = None
        self.angle = self.speed = self.since = 0.0

    def torque(self, value: float) -> None:
        """A torque command [N m] (samples transport)."""
        self.value, self.ripple = value, None

    def harmonic(self, ripple: HarmonicRipple, angle: float, speed: float,
                 now: float) -> None:
        """Coefficients, with the phase joint's angle [rad] and speed [rad/s] of the
        sample they answer, taken as holding at `now` [s] of the frames' clock."""
        self.ripple, self.value = ripple, None
        self.angle, self.speed, self.since = angle, speed, now

    def at(self, now: float) -> float | None:
        """The torque [N m] of a frame sent at `now` [s]; None before any command."""
        if self.ripple is None:
            return self.value
        middle = now + 0.5 * self.frame_period - self.since
        return harmonic_value(self.ripple, self.angle + self.speed * middle)
