"""physics.inverter and kernel.motor_torque: each stage against its closed form, the ideal
inverter changing nothing, and the identification seeing the inverter."""

from __future__ import annotations

import cmath
import math
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.control.secondary_path import SecondaryPath
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.identification import (
    ChirpSettings,
    describe,
    identify,
    inverter_mismatch,
)
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.rig.transport import Transport

H = RigParameters().step  # [s] the physics step


def _response(params: InverterParameters, commands: np.ndarray) -> np.ndarray:
    """The torque applied over each physics step for one command per step."""
    c, s = params.coefficients(H), params.state(H)
    return np.array([kn.motor_torque(c, s, float(u), True) for u in commands])


def test_the_current_loop_step_response_is_the_first_order_mean_over_each_step() -> None:
    """From rest, a unit step: over step s the rig gets the mean of 1 - e^(-w t) over
    [s h, (s + 1) h], exactly (the closed form of a first-order loop)."""
    bandwidth = 1500.0
    w = 2 * math.pi * bandwidth
    steps = np.arange(400)
    applied = _response(InverterParameters(current_loop_bandwidth=bandwidth),
                        np.r_[0.0, np.ones(len(steps))])[1:]
    exact = 1.0 - (np.exp(-w * steps * H) - np.exp(-w * (steps + 1) * H)) / (w * H)
    np.testing.assert_allclose(applied, exact, rtol=0, atol=1e-12)
    # The 63 % point at one time constant 1 / w (106 us at 1.5 kHz), to a step.
    s63 = int(np.argmax(applied >= 1 - math.exp(-1)))
    assert abs((s63 + 0.5) * H - 1 / w) <= H


def test_the_delay_is_whole_physics_steps_and_the_reference_is_limited_and_quantised() -> None:
    params = InverterParameters(inverter_delay=2e-4, torque_limit=30.0,
                                torque_resolution=0.01)
    delay = params.delay_steps(H)
    assert delay == round(2e-4 / H) == 18
    commands = np.r_[0.0, 1.234, 29.996, 45.0, -31.0, 0.0049, 0.0051]
    applied = _response(params, np.repeat(commands, 20))
    # Each command appears `delay` steps after it was given, clipped and rounded.
    expected = np.r_[np.zeros(delay), np.repeat([0.0, 1.23, 30.0, 30.0, -30.0, 0.0, 0.01], 20)]
    np.testing.assert_allclose(applied, expected[: len(applied)], rtol=0, atol=1e-12)


def test_the_inverter_starts_as_if_its_first_command_had_held() -> None:
    params = InverterParameters(current_loop_bandwidth=800.0, inverter_delay=1e-4)
    applied = _response(params, np.full(50, 29.2))
    np.testing.assert_allclose(applied, 29.2, rtol=0, atol=1e-12)


def test_the_ideal_inverter_changes_nothing() -> None:
    commands = 29.2 + 0.5 * np.sin(np.arange(300) * 0.3)
    a, b = Plant(RigParameters()), Plant(RigParameters(), inverter=InverterParameters())
    np.testing.assert_array_equal(a.run(commands), b.run(commands))
    assert b.drive_torque_now(1.5) == 1.5


def test_the_plant_reports_what_the_inverter_applies() -> None:
    plant = Plant(RigParameters(), inverter=InverterParameters(inverter_delay=2e-4))
    plant.step_row(29.0)  # starts the inverter at 29 N m
    assert plant.drive_torque_now(35.0) == 29.0  # the new command is 2 periods away
    plant.step_row(35.0)
    plant.step_row(35.0)
    assert plant.drive_torque_now(35.0) == pytest.approx(35.0, abs=1e-12)


@pytest.mark.parametrize("values", [{"current_loop_bandwidth": -1.0},
                                    {"inverter_delay": 0.02},
                                    {"torque_limit": math.nan},
                                    {"torque_resolution": -0.01}])
def test_bad_inverter_parameters_are_refused(values: dict) -> None:
    with pytest.raises(ParameterError, match=next(iter(values))):
        InverterParameters(**values)


def test_the_identification_sees_the_inverter() -> None:
    """The table identified through a 150 us delay and a 1.5 kHz current loop differs
    from the ideal one by exactly their response at orders 1-3 (0.05 dB / 1 deg):
    e^(-j w tau) / (1 + j f / f_c)."""
    params = RigParameters()
    inverter = InverterParameters(current_loop_bandwidth=1500.0, inverter_delay=150e-6)
    settings = ChirpSettings(sweep_time=2.0, f_low=100.0, f_high=800.0)
    signal = "gear_bearing_loa"
    kw = {"settings": settings, "signals": (signal,), "transport": Transport()}
    ideal = identify(params, **kw)[signal]
    real = identify(params, inverter=inverter, **kw)[signal]
    tau = inverter.delay_steps(params.step) * params.step
    for order in (1, 2, 3):
        f = order * params.mesh_frequency
        ratio = real(f) / ideal(f)
        expected = cmath.exp(-2j * math.pi * f * tau) / (1 + 1j * f / 1500.0)
        print(f"order {order}: |ratio| {20 * math.log10(abs(ratio / expected)):+.3f} dB, "
              f"{math.degrees(cmath.phase(ratio / expected)):+.2f} deg off the closed form")
        assert abs(20 * math.log10(abs(ratio / expected))) < 0.05
        assert abs(math.degrees(cmath.phase(ratio / expected))) < 1.0


def test_a_table_names_the_inverter_it_was_identified_with(tmp_path: Path) -> None:
    params = RigParameters()
    inverter = InverterParameters(current_loop_bandwidth=1500.0, inverter_delay=150e-6)
    path = SecondaryPath(np.array([0.0, 1000.0]), np.ones(2, dtype=complex), "gear_bearing_loa")
    table = tmp_path / "s.csv"
    path.save(table, comment=describe(params, ChirpSettings(), inverter=inverter))
    assert inverter_mismatch(str(table), inverter) is None
    message = inverter_mismatch(str(table), InverterParameters())
    assert "identified with another inverter" in message and "run: ideal" in message
    shipped = secondary_path_file("gear_bearing_loa")
    assert inverter_mismatch(str(shipped), InverterParameters()) is None
    assert "(ideal; run: inverter: current_loop_bandwidth: 1500.0" in inverter_mismatch(
        str(shipped), inverter)
