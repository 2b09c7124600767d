"""closed_loop: with the rig's sensors on, the compiled loop measures each row as the
plant's own stepping does, the same samples however the ticks are grouped."""

from __future__ import annotations

import numpy as np
import pytest

from gear_whine_ros.control.pid import PidGains, PidSpeedController
from gear_whine_ros.offline.closed_loop import ClosedLoop
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.transport import Transport

SENSORS = SensorParameters(encoder_counts=2**14, accelerometer_noise_density=1e-3,
                           noise_seed=11)
TICKS = 1200


def _loop() -> tuple[ClosedLoop, Plant]:
    plant = Plant(RigParameters(), sensors=SENSORS)
    pid = PidSpeedController(PidGains(), plant.target_gear_speed, plant.period)
    pid.preset(plant.static_drive_torque, plant.target_gear_speed)
    return ClosedLoop(plant, pid), plant


def _run(chunk: int) -> np.ndarray:
    loop, _ = _loop()
    rows = np.zeros((TICKS, kn.N_OUT))
    steady, ripple = np.zeros(TICKS), np.zeros(TICKS)
    for start in range(0, TICKS, chunk):
        part = slice(start, start + chunk)
        loop.run(rows[part], steady[part], ripple[part])
    return rows


@pytest.mark.slow
def test_the_compiled_loop_measures_every_row_the_same_in_any_chunks() -> None:
    whole, chunked = _run(TICKS), _run(97)
    np.testing.assert_array_equal(whole, chunked)
    q = 2 * np.pi / SENSORS.encoder_counts
    angles = whole[:, kn.O_POS + 1]
    np.testing.assert_allclose(angles / q, np.round(angles / q), atol=1e-6)  # counts


def test_sensors_reach_the_bag_and_the_same_seed_gives_the_same_run() -> None:
    runs = [simulate(RigParameters(), 0.05, progress=False, transport=Transport(t),
                     sensors=SENSORS) for t in ("blocks", "blocks", "samples")]
    np.testing.assert_array_equal(runs[0].rows, runs[1].rows)
    ideal = simulate(RigParameters(), 0.05, progress=False, transport=Transport("blocks"))
    noise = runs[0].rows[:, kn.O_ACC + 1] - ideal.rows[:, kn.O_ACC + 1]
    assert np.std(noise) > 0.5 * 1e-3 * np.sqrt(5000.0)  # the noise is in the samples
    q = 2 * np.pi / SENSORS.encoder_counts
    for run in runs:
        angles = run.rows[:, kn.O_POS + 1]
        np.testing.assert_allclose(angles / q, np.round(angles / q), atol=1e-6)
