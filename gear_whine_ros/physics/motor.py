"""The traction motor's commands: the drive torque it forms at every physics step.

M_d = T_s + u: T_s is the speed loop's steady torque, held until the next command; the
torque ripple u is formed by the motor itself at each RK4 step of the plant
(physics.kernel.run_block), held over the step as an inverter holds its torque
reference over a PWM period:

* HarmonicRipple: u = clip(gain * sum_h w_c,h cos(h phi) + w_s,h sin(h phi), +-limit),
  phi = teeth * the angle of a joint, from the motor's own state: a traction inverter
  injecting harmonic torque synthesises it from its rotor angle, with coefficients its
  controller updates far less often than it samples;
* HeldRipple: torque samples, each held from its time until the next (the torque a drive
  applies from its command frames);
* None: no ripple.

A fade scales u: a stale or dropped command fades to zero over some periods, never in
one step (fade0 at the first period of a block, falling by fade_step per period).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAX_ORDER = 50  # the highest harmonic h of a harmonic command (the FxLMS's limit too)


@dataclass(frozen=True)
class HarmonicRipple:
    """Harmonic coefficients of the ripple, in force from `time` on."""

    time: float  # [s]
    orders: np.ndarray  # int64 harmonics h of the phase
    weights: np.ndarray  # (w_c,1, w_s,1, w_c,2, ...) [N m]
    joint: int  # phase reference: JOINT_NAMES index (0 drive, 1 gear, 2 pinion, 3 load)
    teeth: float  # phi = teeth * angle of the joint
    gain: float  # [0, 1], scales the whole ripple (the controller's own fades)
    limit: float  # [N m] |u| at most

    def __post_init__(self) -> None:
        if len(self.weights) != 2 * len(self.orders):
            raise ValueError("HarmonicRipple: need two weights per order")
        if not (self.limit > 0 and 0.0 <= self.gain <= 1.0 and 0 <= self.joint <= 3):
            raise ValueError("HarmonicRipple: need limit > 0, gain in [0, 1], joint 0-3")


@dataclass(frozen=True)
class HeldRipple:
    """Torque samples [N m], each held from its time [s] (increasing) until the next."""

    time: np.ndarray
    torque: np.ndarray

    def __post_init__(self) -> None:
        if len(self.time) == 0 or len(self.time) != len(self.torque):
            raise ValueError("HeldRipple: need one torque per time, at least one")


@dataclass(frozen=True)
class MotorCommand:
    """What the motor is told for a block of periods."""

    steady: float  # T_s [N m]
    ripple: HarmonicRipple | HeldRipple | None = None
    fade0: float = 1.0  # ripple scale over the first period
    fade_step: float = 0.0  # decrease of the scale per period

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.steady, self.fade0, self.fade_step)):
            raise ValueError("MotorCommand: steady torque and fade must be finite")


def carried_weights(was: HarmonicRipple, weights: np.ndarray,
                    new: HarmonicRipple) -> np.ndarray | None:
    """The coefficients `weights` of the set `was` in force, as a ramp to `new` starts
    from them: scaled by was.gain / new.gain, since the synthesis scales both sets by the
    new gain; None where the orders or the phase reference differ (the ramp then starts
    from zero). The plant's motor and a CAN drive's frames ramp alike."""
    if (was.joint != new.joint or was.teeth != new.teeth
            or not np.array_equal(was.orders, new.orders)):
        return None
    return weights * (was.gain / new.gain if new.gain > 0 else 0.0)


def harmonic_value(ripple: HarmonicRipple, angle: float) -> float:
    """The ripple at an angle of its phase joint [rad]: the formula the kernel
    synthesises at every physics step (kernel._harmonic), for callers outside it."""
    phase = ripple.teeth * angle
    h = ripple.orders
    u = ripple.gain * float(np.sum(ripple.weights[0::2] * np.cos(h * phase)
                                   + ripple.weights[1::2] * np.sin(h * phase)))
    return min(max(u, -ripple.limit), ripple.limit)
