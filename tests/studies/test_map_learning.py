"""Learning a weight map over a sweep, and what it gives: the weights a stationary run
converges to, a warm start within 50 ms, the map recorded in the bag."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.map_learning import learn_map

pytestmark = pytest.mark.slow

SIGNAL = "gear_bearing_loa"
WARM_ON = 1.0  # [s]


@pytest.fixture(scope="module")
def control() -> Control:
    return Control(FxlmsConfig(error_signal=SIGNAL),
                   load_secondary_path(secondary_path_file(SIGNAL, True)))


@pytest.fixture(scope="module")
def learned(control: Control):
    return learn_map(RigParameters(), control, 190.0, 210.0, rate=4.0)


def test_the_map_holds_the_weights_a_stationary_run_converges_to(learned, control) -> None:
    """At mesh 200 Hz the map's weights are those of 3 s of B at 200 Hz, within -30 dB
    (the vector error of each order's complex weight against its size)."""
    assert learned.kept_bins == learned.bins == 20
    run = simulate(RigParameters(mesh_frequency=200.0), 3.0, progress=False,
                   control=Control(control.config, control.secondary_path, 0.5))
    final = run.weights[-1]
    mapped = learned.weight_map.at(float(run.figures["mesh_frequency_hz"]))[0]
    for i in range(3):
        w, m = complex(*final[2 * i : 2 * i + 2]), complex(*mapped[2 * i : 2 * i + 2])
        assert 20 * math.log10(abs(m - w) / abs(w)) < -30.0, (i, w, m)


def _order_attenuation(run: Path, base: Path) -> tuple[np.ndarray, np.ndarray]:
    """Per block of 2 mesh periods: its centre time and the attenuation at orders 1-3."""
    blocks = []
    for bag in (run, base):
        d = analysis.load(bag)
        whole, block, count, (x,) = analysis.block_phasors(
            d.theta_gear, d.teeth_gear, [d.signals["y_g_ddot"]], (1, 2, 3), 2)
        blocks.append((np.bincount(block, d.time[whole]) / count, x))
    (t, e), (_, d) = blocks
    n = min(len(e), len(d))
    return t[:n], 20 * np.log10(np.abs(d[:n]) / np.abs(e[:n]))


def test_a_warm_start_on_the_map_reaches_20_db_within_50_ms(learned, tmp_path: Path) -> None:
    """B switched on at mesh 200 Hz with the map: every order of y_g'' 20 dB below the
    uncontrolled twin in every block of 2 mesh periods that starts 50 ms after the
    switch or later (measured 31-34 dB at order 1, 43-55 dB at orders 2 and 3)."""
    learned.weight_map.write(tmp_path / "map.csv")
    common = ["--duration", "1.3", "--quiet", "--speed-profile", "constant:200"]
    assert cli_main(["simulate", *common, "--out", str(tmp_path / "base")]) == 0
    assert cli_main(["simulate", *common, "--out", str(tmp_path / "warm"), "--controller",
                     "B", "--control-start", str(WARM_ON), "--weight-map",
                     str(tmp_path / "map.csv")]) == 0
    t, att = _order_attenuation(tmp_path / "warm", tmp_path / "base")
    late = t - 2 / 200.0 / 2 >= WARM_ON + 0.05  # blocks that start 50 ms after the switch
    print(f"\nwarm start: attenuation from 50 ms after the switch on, lowest per order "
          f"{np.round(att[late].min(axis=0), 1)} dB")
    assert np.all(att[late] >= 20.0)
    # The map and its rows are recorded with the run's settings.
    recorded = json.loads(analysis.read_rig_bag(tmp_path / "warm")["/fxlms/config"]["texts"][0])
    rows = np.array(recorded["weight_map"]["rows"])
    np.testing.assert_allclose(rows[:, 0], learned.weight_map.frequency, rtol=1e-11)
    np.testing.assert_allclose(rows[:, 1:], learned.weight_map.weights, rtol=1e-11)


def test_a_map_that_does_not_fit_is_refused_in_one_line(learned, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    learned.weight_map.write(tmp_path / "map.csv")
    code = cli_main(["simulate", "--duration", "1", "--quiet", "--controller", "B",
                     "--weight-map", str(tmp_path / "map.csv"), "--speed-profile",
                     "constant:150"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "covers mesh 190.0-210.0 Hz, the run reaches 150-150 Hz" in err
