"""drive/drive_command.py: what a frame carries, and the ramp between coefficient sets."""

from __future__ import annotations

import numpy as np
import pytest

from gear_whine_ros.drive.drive_command import MAX_RAMP, DriveCommand
from gear_whine_ros.physics.motor import HarmonicRipple, harmonic_value

FRAME = 1e-3  # [s]
PERIOD = 2e-3  # [s] between coefficient sets: blocks of 20 at 10 kHz


def _set(w_cos: float, w_sin: float, gain: float = 1.0) -> HarmonicRipple:
    return HarmonicRipple(0.0, np.array([1]), np.array([w_cos, w_sin]), 1, 70.0, gain, 20.0)


def _frames(command: DriveCommand, start: float, n: int) -> np.ndarray:
    return np.array([command.at(start + k * FRAME) for k in range(n)])


def test_a_first_set_rises_from_zero_and_then_is_the_set_itself() -> None:
    command = DriveCommand(FRAME)
    ripple = _set(2.0, 0.0)
    command.harmonic(ripple, angle=0.0, speed=0.0, now=0.0)
    assert command.at(-FRAME) == 0.0  # the ramp's start: nothing yet
    assert command.at(0.0) == pytest.approx(1.0)  # the middle of the first frame: half way
    assert command.at(FRAME) == pytest.approx(harmonic_value(ripple, 0.0))


def test_a_new_set_ramps_from_the_one_in_force_across_the_interval_it_came_after() -> None:
    command = DriveCommand(FRAME)
    command.harmonic(_set(1.0, 0.0), angle=0.0, speed=0.0, now=0.0)
    command.harmonic(_set(3.0, 0.0), angle=0.0, speed=0.0, now=PERIOD)
    # Frames sent at PERIOD - 0.5 FRAME .. : their middles at PERIOD + 0, 1, 2 ms.
    got = _frames(command, PERIOD - 0.5 * FRAME, 4)
    np.testing.assert_allclose(got, [1.0, 2.0, 3.0, 3.0])


def test_a_set_after_a_silence_ramps_over_the_stale_bound_at_most() -> None:
    command = DriveCommand(FRAME)
    command.harmonic(_set(1.0, 0.0), angle=0.0, speed=0.0, now=0.0)
    command.harmonic(_set(0.0, 0.0), angle=0.0, speed=0.0, now=1.0)
    assert command.ramp == MAX_RAMP
    assert command.at(1.0 + 0.5 * MAX_RAMP - 0.5 * FRAME) == pytest.approx(0.5)


def test_the_gain_of_the_old_set_is_kept_through_the_ramp() -> None:
    """A set at gain 0.5 then the same weights at gain 1: the torque starts from half."""
    command = DriveCommand(FRAME)
    command.harmonic(_set(2.0, 0.0, gain=0.5), angle=0.0, speed=0.0, now=0.0)
    command.harmonic(_set(2.0, 0.0, gain=1.0), angle=0.0, speed=0.0, now=PERIOD)
    assert command.at(PERIOD - 0.5 * FRAME) == pytest.approx(1.0)
    assert command.at(2 * PERIOD) == pytest.approx(2.0)


def test_frames_follow_the_phase_extrapolated_from_the_sample() -> None:
    command = DriveCommand(FRAME)
    ripple = _set(0.0, 1.0)
    speed = 2 * np.pi * 200.0 / 70.0  # [rad/s]: mesh 200 Hz
    command.harmonic(ripple, angle=0.0, speed=speed, now=0.0)
    later = 0.01  # past the ramp
    assert command.at(later) == pytest.approx(
        harmonic_value(ripple, speed * (later + 0.5 * FRAME)))
