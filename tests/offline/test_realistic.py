"""config/realistic.yaml: a preset both the offline runner and the graph take, whose
sensors set the floor of the spectra at the noise density it names."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import signal

from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.config import load_parameter_file
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.graph.plan import NODE_NAMES
from gear_whine_ros.graph.rig_launcher import prepare
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters

PRESET = Path(__file__).resolve().parents[2] / "config" / "realistic.yaml"


def _plant_section() -> dict:
    return load_parameter_file(PRESET, NODE_NAMES)["plant_node"]


def _sensors() -> SensorParameters:
    return SensorParameters(**{f.name: v for f in dataclasses.fields(SensorParameters)
                               if (v := _plant_section().get(f.name)) is not None})


def _inverter() -> InverterParameters:
    return InverterParameters(**{f.name: v for f in dataclasses.fields(InverterParameters)
                                 if (v := _plant_section().get(f.name)) is not None})


def test_the_graph_takes_the_preset(tmp_path: Path) -> None:
    # The shipped tables hold the ideal motor: the launcher says so.
    with pytest.warns(UserWarning, match="identified with another inverter"):
        _, setup = prepare("B", 1.0, tmp_path / "run", params=PRESET)
    assert setup.sensors == _sensors() and not setup.sensors.ideal
    assert setup.inverter == _inverter() and not setup.inverter.ideal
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
        f.name for cls in (SensorParameters, InverterParameters)
        for f in dataclasses.fields(cls)}


def test_the_same_seed_gives_the_same_bag(tmp_path: Path) -> None:
    """Controller B on the preset (sensors and inverter), seed 1 twice: identical bags,
    every message byte for byte. (Its attenuation, and another seed's:
    tests/studies/test_robustness.py.)"""
    signal_b = CONTROLLERS["B"]
    path = load_secondary_path(secondary_path_file(signal_b, True))
    control = Control(FxlmsConfig(error_signal=signal_b, path_gain_error=1.1,
                                  path_phase_error=10.0), path, start_time=0.5)
    bags = []
    for name in ("a", "b"):
        bags.append(tmp_path / name)
        simulate(RigParameters(), 1.0, out=bags[-1], progress=False, control=control,
                 sensors=_sensors(), inverter=_inverter())
    first, again = read_bag(bags[0]), read_bag(bags[1])
    assert first.topic_names == again.topic_names
    np.testing.assert_array_equal(first.time_ns, again.time_ns)
    assert first.data == again.data


def test_simulate_warns_that_the_shipped_table_holds_another_inverter(
        capsys: pytest.CaptureFixture[str]) -> None:
    from gear_whine_ros.cli.main import main as cli_main

    assert cli_main(["simulate", "--controller", "B", "--duration", "0.6", "--quiet",
                     "--config", str(PRESET)]) == 0
    err = capsys.readouterr().err
    assert "identified with another inverter (ideal; run: inverter: " in err
