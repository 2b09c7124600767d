"""config/realistic.yaml: a preset both the offline runner and the graph take, whose
sensors set the floor of the spectra at the noise density it names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy import signal

from gear_whine_ros.config import load_parameter_file
from gear_whine_ros.graph import NODE_NAMES
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig_launcher import prepare
from gear_whine_ros.simulate import simulate

PRESET = Path(__file__).resolve().parents[1] / "config" / "realistic.yaml"


def _sensors() -> SensorParameters:
    plant = load_parameter_file(PRESET, NODE_NAMES)["plant_node"]
    return SensorParameters(**plant)


def test_the_graph_takes_the_preset(tmp_path: Path) -> None:
    _, setup = prepare("B", 1.0, tmp_path / "run", params=PRESET)
    assert setup.sensors == _sensors() and not setup.sensors.ideal
    assert (setup.fxlms.path_gain_error, setup.fxlms.path_phase_error) == (1.1, 10.0)


def test_the_floor_between_the_orders_is_the_accelerometers_noise_density() -> None:
    sensors = _sensors()
    run = simulate(RigParameters(), 0.6, progress=False, sensors=sensors)
    y = run.rows[1000:, kn.O_ACC + 1]  # y_g'' after the start
    f, psd = signal.welch(y, fs=10_000.0, nperseg=2048)
    between = (f > 230) & (f < 370)  # between orders 1 (200 Hz) and 2 (400 Hz)
    floor_db = 10 * np.log10(np.median(psd[between]) / sensors.accelerometer_noise_density**2)
    print(f"\ny_g'' floor between orders 1 and 2: {floor_db:+.2f} dB re the density^2")
    assert abs(floor_db) < 3.0
    ideal = simulate(RigParameters(), 0.6, progress=False).rows[1000:, kn.O_ACC + 1]
    f, psd_ideal = signal.welch(ideal, fs=10_000.0, nperseg=2048)
    # The ideal rig there: leakage of the order lines only, 30 dB and more below.
    assert np.median(psd_ideal[between]) < 1e-3 * np.median(psd[between])


def test_every_preset_value_is_a_known_parameter() -> None:
    sections = yaml.safe_load(PRESET.read_text())
    assert set(sections) == {"/**/plant_node", "/**/fxlms_node"}
    assert set(sections["/**/plant_node"]["ros__parameters"]) <= {
        f.name for f in SensorParameters.__dataclass_fields__.values()}
