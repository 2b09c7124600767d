"""The weight map: its file, its checks, and the FxLMS adding it at the current speed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.control.weight_map import WeightMap, load_weight_map
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.core.resources import secondary_path_file

TEETH, PERIOD = 70, 1e-4
SIGNAL = "gear_bearing_loa"


def _map() -> WeightMap:
    f = np.array([100.0, 200.0, 300.0])
    w = np.array([[0.1, -0.2, 0.3, 0.0, 0.05, 0.01],
                  [0.3, 0.2, -0.1, 0.4, 0.0, -0.02],
                  [0.5, 0.6, 0.1, 0.2, 0.02, 0.03]])
    return WeightMap(SIGNAL, (1, 2, 3), f, w, 20.0)


def test_a_written_map_reads_back(tmp_path: Path) -> None:
    m = _map()
    back = load_weight_map(m.write(tmp_path / "map.csv"))
    assert back.orders == (1, 2, 3) and back.error_signal == SIGNAL and back.load_torque == 20
    np.testing.assert_array_equal(back.frequency, m.frequency)
    np.testing.assert_array_equal(back.weights, m.weights)
    np.testing.assert_allclose(back.at(150.0), [[0.2, 0.0, 0.1, 0.2, 0.025, -0.005]])


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("# orders: 1 2 3\n", ""), "missing '# orders: ...' line"),
    (lambda t: t.replace("w_sin_3", "w_sin_4"), "columns must be mesh_frequency_hz,w_cos_1"),
    (lambda t: t.replace("200,", "90,"), "finite, increasing mesh_frequency_hz"),
    (lambda t: t.replace("0.3,0.2", "nan,0.2"), "finite weight columns"),
    (lambda t: t.replace("0.3,0.2", "x,0.2"), "line 7 holds a value that is not a number"),
    (lambda t: t.replace("# load_torque: 20", "# load_torque: heavy"), "a number"),
])
def test_a_bad_file_is_one_clear_error(tmp_path: Path, edit, message: str) -> None:
    path = _map().write(tmp_path / "map.csv")
    path.write_text(edit(path.read_text()))
    with pytest.raises(InputFileError, match=message):
        load_weight_map(path)


def test_the_map_must_fit_the_controller() -> None:
    m = _map()
    with pytest.raises(InputFileError, match="holds orders \\[1, 2, 3\\], the FxLMS controls "
                                             "\\[1, 2\\]"):
        m.require(SIGNAL, (1, 2), (150, 250))
    with pytest.raises(InputFileError, match="learned for gear_bearing_loa"):
        m.require("pinion_angular_acceleration", (1, 2, 3), (150, 250))
    with pytest.raises(InputFileError,
                       match=r"covers mesh 100\.0-300\.0 Hz, the run reaches 90-250"):
        m.require(SIGNAL, (1, 2, 3), (90, 250))
    m.require(SIGNAL, (1, 2, 3), (101, 299))


def _controller(weight_map: WeightMap | None) -> FxlmsController:
    path = load_secondary_path(secondary_path_file(SIGNAL, True))
    return FxlmsController(FxlmsConfig(error_signal=SIGNAL), path, PERIOD, TEETH, 200.0,
                           (150.0, 250.0), weight_map)


def test_the_fxlms_outputs_the_maps_weights_at_its_speed() -> None:
    """Adaptation off, no adapted weights: the ripple is the map's at the speed."""
    c = _controller(_map())
    c.adapting = False
    c.enabled = True
    speed = 2 * math.pi * 150.0 / TEETH
    for k in range(2000):  # the speed filter settles
        theta = speed * k * PERIOD
        y = c.update(theta, speed, 0.0)
    expected = _map().at(150.0)[0]
    np.testing.assert_allclose(c.applied_weights(), expected, rtol=1e-9)
    phase = TEETH * theta
    ripple = sum(expected[2 * i] * math.cos(h * phase) + expected[2 * i + 1] * math.sin(
        h * phase) for i, h in enumerate((1, 2, 3)))
    assert y == pytest.approx(ripple, rel=1e-9)
    assert np.all(c.weights == 0.0)  # the adapted part


def test_in_a_run_up_the_map_is_read_at_the_speed_not_the_filtered_one() -> None:
    """Mesh 150 -> 250 Hz at 100 Hz/s: the filtered speed lags by 3.2 Hz (5 Hz low-pass);
    the map is read within 0.05 Hz of the true mesh frequency."""
    c = _controller(_map())
    c.adapting = False
    c.enabled = True
    theta, lags = 0.0, []
    for k in range(10_000):
        f = 150.0 + 100.0 * k * PERIOD
        speed = 2 * math.pi * f / TEETH
        theta += speed * PERIOD
        c.update(theta, speed, 0.0)
        if k > 5000:
            f_read = np.interp(c.applied_weights()[0], _map().weights[:, 0], _map().frequency)
            lags.append(f - f_read)
    assert max(abs(v) for v in lags) < 0.05


def test_without_a_map_the_applied_weights_are_the_adapted_ones() -> None:
    c = _controller(None)
    c.weights[:] = np.arange(6.0)
    np.testing.assert_array_equal(c.applied_weights(), np.arange(6.0))
