"""physics.sensors: ideal by default, noise at its density, ADC steps and range, encoder
counts differentiated as the DAQ does, the same samples for the same seed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.motor import MotorCommand
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.physics.sensors import SensorModel, SensorParameters

PERIOD = 1e-4  # [s] 10 kHz
ACC = slice(kn.O_ACC, kn.O_ACC + 4)


@pytest.fixture(scope="module")
def plant_rows() -> np.ndarray:
    plant = Plant(RigParameters())
    rows, _ = plant.step_block(400, MotorCommand(plant.static_drive_torque))
    return rows.copy()


def test_the_default_sensors_change_nothing(plant_rows: np.ndarray) -> None:
    rows = plant_rows.copy()
    SensorModel(SensorParameters(), PERIOD).measure(rows)
    np.testing.assert_array_equal(rows, plant_rows)


def test_accelerometer_noise_has_its_density_over_the_daq_band() -> None:
    density = 5e-4  # [m/s^2/sqrt(Hz)]
    rows = np.zeros((200_000, kn.N_OUT))
    SensorModel(SensorParameters(accelerometer_noise_density=density), PERIOD).measure(rows)
    noise = rows[:, kn.O_ACC + 1]  # y_g''
    assert np.std(noise) == pytest.approx(density * math.sqrt(0.5 / PERIOD), rel=0.01)
    _, psd = signal.welch(noise, fs=1 / PERIOD, nperseg=4096)
    level_db = 10 * np.log10(np.mean(psd[1:-1]) / density**2)
    assert abs(level_db) < 0.5  # the floor at the density (one-sided PSD)
    assert not np.any(rows[:, : kn.O_ACC]) and not np.any(rows[:, kn.O_ACC + 4:])


def test_the_adc_quantises_to_its_step_and_clips_at_its_range() -> None:
    full, bits = 100.0, 8
    rows = np.zeros((1001, kn.N_OUT))
    rows[:, ACC] = np.linspace(-150.0, 150.0, 1001)[:, None]
    params = SensorParameters(accelerometer_range=full, adc_bits=bits)
    SensorModel(params, PERIOD).measure(rows)
    step = full / 2 ** (bits - 1)
    out = rows[:, kn.O_ACC]
    np.testing.assert_allclose(out / step, np.round(out / step), atol=1e-9)
    assert out.min() == -full and out.max() == full
    inside = np.abs(np.linspace(-150.0, 150.0, 1001)) < full - step
    assert np.max(np.abs(out[inside] - np.linspace(-150.0, 150.0, 1001)[inside])) <= step / 2


def test_sensitivity_error_scales_the_signal() -> None:
    rows = np.ones((10, kn.N_OUT))
    SensorModel(SensorParameters(accelerometer_sensitivity_error=0.05), PERIOD).measure(rows)
    np.testing.assert_allclose(rows[:, ACC], 1.05)


def test_encoder_counts_are_differentiated_as_the_daq_does(plant_rows: np.ndarray) -> None:
    counts = 2**12
    rows = plant_rows.copy()
    SensorModel(SensorParameters(encoder_counts=counts), PERIOD).measure(rows)
    q = 2 * math.pi / counts
    angles = rows[:, kn.O_POS : kn.O_POS + 4]
    np.testing.assert_allclose(angles / q, np.round(angles / q), atol=1e-6)
    assert np.max(np.abs(angles - plant_rows[:, kn.O_POS : kn.O_POS + 4])) < q
    increments = np.diff(angles, axis=0)
    np.testing.assert_allclose(rows[1:, kn.O_VEL : kn.O_VEL + 4], increments / PERIOD,
                               rtol=1e-12)
    np.testing.assert_allclose(rows[2:, kn.O_ALPHA : kn.O_ALPHA + 4],
                               np.diff(increments, axis=0) / PERIOD**2, rtol=1e-9, atol=1e-6)
    # The mean speed survives quantisation; the second difference is noise of q / T^2.
    true_speed = plant_rows[1:, kn.O_VEL + 1].mean()  # over n periods: within q / (n T)
    n = len(rows) - 1
    assert abs(rows[1:, kn.O_VEL + 1].mean() - true_speed) <= q / (n * PERIOD) + 1e-9
    alpha_error = rows[2:, kn.O_ALPHA + 1] - plant_rows[2:, kn.O_ALPHA + 1]
    assert np.max(np.abs(alpha_error)) <= 2 * q / PERIOD**2 + 1e-6
    assert np.std(alpha_error) > 0.1 * q / PERIOD**2  # and it is there
    np.testing.assert_array_equal(rows[:, ACC], plant_rows[:, ACC])  # accelerometers ideal


def test_angular_accelerometers_replace_the_encoders_second_difference(
        plant_rows: np.ndarray) -> None:
    rows = plant_rows.copy()
    params = SensorParameters(encoder_counts=2**12, angular_acceleration_source="accelerometer",
                              angular_accelerometer_noise_density=1e-3)
    SensorModel(params, PERIOD).measure(rows)
    alpha = slice(kn.O_ALPHA, kn.O_ALPHA + 4)
    error = rows[:, alpha] - plant_rows[:, alpha]
    assert np.std(error) == pytest.approx(1e-3 * math.sqrt(0.5 / PERIOD), rel=0.15)


def test_the_same_seed_gives_the_same_samples_however_the_ticks_are_grouped(
        plant_rows: np.ndarray) -> None:
    params = SensorParameters(encoder_counts=2**16, accelerometer_noise_density=1e-3,
                              noise_seed=7)
    whole = plant_rows.copy()
    SensorModel(params, PERIOD).measure(whole)
    chunked = plant_rows.copy()
    model = SensorModel(params, PERIOD)
    for start in range(0, len(chunked), 37):
        model.measure(chunked[start : start + 37])
    np.testing.assert_array_equal(whole, chunked)
    other = plant_rows.copy()
    SensorModel(SensorParameters(encoder_counts=2**16, accelerometer_noise_density=1e-3,
                                 noise_seed=8), PERIOD).measure(other)
    assert not np.array_equal(other[:, ACC], whole[:, ACC])


@pytest.mark.parametrize(("values", "message"), [
    (dict(encoder_counts=-1), "encoder_counts"),
    (dict(encoder_counts=1.5), "must be an integer"),
    (dict(accelerometer_noise_density=float("nan")), "accelerometer_noise_density"),
    (dict(adc_bits=16), "needs the accelerometer ranges"),
    (dict(angular_acceleration_source="gyro"), "not one of"),
])
def test_bad_sensor_parameters_are_refused(values: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        SensorParameters(**values)
