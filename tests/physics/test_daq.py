"""Sensor sampling: the DAQ's anti-aliasing keeps mesh harmonics 47-49 off orders 1-3."""

from __future__ import annotations

import numpy as np
import pytest

from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import MESH
from gear_whine_ros.rig.transport import Transport

MESH_HZ = 200.0
CHANNELS = {
    "gear angular acceleration": kn.O_ALPHA + 1,
    "pinion angular acceleration": kn.O_ALPHA + 2,
    "gear bearing LOA": kn.O_ACC + 1,
    "gear bearing PLOA": kn.O_ACC,
    "normal force (DAQ window)": MESH.start + MESH_FIELDS.index("normal_force_daq"),
    "transmission error (DAQ window)": MESH.start + MESH_FIELDS.index("transmission_error_daq"),
}


def _orders(x: np.ndarray, rate: float, periods: int = 100) -> np.ndarray:
    """Amplitudes at mesh orders 1-3 from an FFT over a whole number of mesh periods."""
    n = round(periods * rate / MESH_HZ)
    spectrum = np.fft.rfft(x[-n:]) / n * 2.0
    return np.abs(spectrum[[periods, 2 * periods, 3 * periods]])


@pytest.fixture(scope="module")
def runs() -> dict[float, np.ndarray]:
    rows = {}
    for rate, dt in ((10_000.0, 1e-5), (100_000.0, 1e-6)):
        # A speed loop every sample at both rates: only the acquisition differs.
        rows[rate] = simulate(RigParameters(sensor_rate=rate, time_step=dt), 0.8,
                              progress=False, transport=Transport("samples")).rows
    return rows


@pytest.mark.parametrize("channel", list(CHANNELS))
def test_orders_at_10khz_match_a_100khz_acquisition(runs: dict, channel: str) -> None:
    column = CHANNELS[channel]
    fine = _orders(runs[100_000.0][:, column], 100_000.0)
    sampled = _orders(runs[10_000.0][:, column], 10_000.0)
    # The triangular (sinc^2) window's own gain at the orders is known; undo it.
    sampled /= np.sinc(MESH_HZ * np.arange(1, 4) / 10_000.0) ** 2
    error_db = 20 * np.log10(sampled / fine)
    print(f"{channel}: 10 kHz vs 100 kHz at orders 1-3 [dB]: {np.round(error_db, 3)}")
    assert np.all(np.abs(error_db) < 0.2)


def test_point_sampling_would_alias(runs: dict) -> None:
    # Taking every 10th sample of the 100 kHz record (no anti-aliasing at 10 kHz) folds
    # harmonics 49, 48, 47 onto orders 1, 2, 3: the check above would then fail.
    column = CHANNELS["gear angular acceleration"]
    fine = _orders(runs[100_000.0][:, column], 100_000.0)
    decimated = _orders(runs[100_000.0][9::10, column], 10_000.0)
    error_db = 20 * np.log10(decimated / fine)
    print(f"point-sampled at 10 kHz vs 100 kHz [dB]: {np.round(error_db, 2)}")
    assert np.max(np.abs(error_db)) > 1.0
