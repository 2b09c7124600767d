"""The event-split RK4 converges at 4th order and the default step is accurate enough."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import MESH, Plant

RATE = 5000.0  # a sensor period of 2e-4 s is a multiple of every step below
DURATION = 0.05  # ten mesh periods from the static equilibrium, start-up transient included


def _transmission_error(dt: float) -> np.ndarray:
    plant = Plant(RigParameters(time_step=dt, sensor_rate=RATE))
    rows = plant.run(np.full(round(DURATION * RATE), plant.static_drive_torque))
    return rows[:, MESH.start]  # transmission_error is the first mesh field


def test_transmission_error_converges_at_fourth_order() -> None:
    reference = _transmission_error(2.5e-7)
    pp = np.ptp(reference[len(reference) // 2 :])
    steps = (4e-5, 2e-5, 1e-5)
    errors = [np.max(np.abs(_transmission_error(dt) - reference)) for dt in steps]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    print("TE error / TE p-p at dt", steps, ":", [f"{e / pp:.2e}" for e in errors],
          "orders", [f"{o:.2f}" for o in orders])
    assert min(orders) >= 3.5
    default_error = np.max(np.abs(_transmission_error(RigParameters().time_step) - reference))
    print(f"default step {RigParameters().time_step:.4g} s: TE error / TE p-p "
          f"{default_error / pp:.2e}")
    assert default_error <= 1e-4 * pp


def test_paper_step_is_selectable() -> None:
    p = RigParameters(time_step=1e-6)
    assert p.substeps == 100
    assert p.step == 1e-6


def test_step_is_reduced_to_divide_the_sensor_period() -> None:
    p = RigParameters(time_step=3e-5, sensor_rate=10000.0)
    assert p.substeps == 4
    assert math.isclose(p.step, 2.5e-5)


def test_unstable_step_is_refused_and_the_limit_is_stable() -> None:
    with pytest.raises(ParameterError, match=r"'time_step' = 0\.0001 s is outside the allowed"):
        Plant(RigParameters(time_step=1e-4))
    # The largest allowed step (5e-5 divides 1e-4; the limit is ~8e-5) stays bounded.
    plant = Plant(RigParameters(time_step=5e-5))
    rows = plant.run(np.full(2000, plant.static_drive_torque))
    assert np.all(np.isfinite(rows))
    assert np.ptp(rows[1000:, MESH.start]) < 1e-5  # TE stays micrometres
