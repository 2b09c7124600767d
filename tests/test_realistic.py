"""config/realistic.yaml: a preset both the offline runner and the graph take, whose
sensors set the floor of the spectra at the noise density it names."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import yaml
from scipy import signal

from gear_whine_ros import analysis
from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.config import load_parameter_file
from gear_whine_ros.control.fxlms import CONTROLLERS, FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.graph import NODE_NAMES
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.resources import secondary_path_file
from gear_whine_ros.rig_launcher import prepare
from gear_whine_ros.simulate import Control, simulate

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


def _attenuation(bag: Path, baseline: Path) -> np.ndarray:
    a = analysis.analyse(analysis.load(bag), 1.5, 2.0).orders["y_g_ddot"]
    b = analysis.analyse(analysis.load(baseline), 1.5, 2.0).orders["y_g_ddot"]
    return 20 * np.log10(b / a)


def test_the_same_seed_gives_the_same_bag_and_b_still_works_with_any(tmp_path: Path) -> None:
    """Controller B on the preset: seed 1 twice gives identical bags (every message);
    with seed 1 or 2, y_g'' is reduced at orders 1-3 by >= 10 dB. (How much more differs
    between seeds by up to 10 dB: the residual sits at the noise floor, and one 0.5 s
    window's order amplitude there is a random variable of the noise.)"""
    signal_b = CONTROLLERS["B"]
    path = load_secondary_path(secondary_path_file(signal_b, True))
    control = Control(FxlmsConfig(error_signal=signal_b, path_gain_error=1.1,
                                  path_phase_error=10.0), path, start_time=0.5)
    bags = {}
    for name, seed, ctrl in (("a", 1, control), ("b", 1, control), ("c", 2, control),
                             ("base", 1, None)):
        sensors = dataclasses.replace(_sensors(), noise_seed=seed)
        bags[name] = tmp_path / name
        simulate(RigParameters(), 2.0, out=bags[name], progress=False, control=ctrl,
                 sensors=sensors)
    first, again = read_bag(bags["a"]), read_bag(bags["b"])
    assert first.topic_names == again.topic_names
    np.testing.assert_array_equal(first.time_ns, again.time_ns)
    assert first.data == again.data  # every message, byte for byte
    one, two = _attenuation(bags["a"], bags["base"]), _attenuation(bags["c"], bags["base"])
    print(f"\nB on the preset, y_g'' at orders 1-3: seed 1 {np.round(one, 1)} dB, seed 2 "
          f"{np.round(two, 1)} dB")
    assert np.all(one >= 10.0) and np.all(two >= 10.0)
