"""gear-whine robustness on a few of its rigs: the preset (B's floor-limited attenuation,
another seed within 1 dB), a phase error past 90 deg (detected and faded), the report."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.robustness import (
    CONTROLLER_NAMES,
    OWN,
    SEGMENT_PERIODS,
    WHINE,
    Rig,
    load_preset,
    measure,
    noise_floor,
    quantisation_floor,
)
from gear_whine_ros.studies.robustness_report import report

pytestmark = pytest.mark.slow  # the robustness study's runs


@pytest.fixture(scope="module")
def study():
    preset = load_preset()
    other = dataclasses.replace(preset, name="preset, next seed", sensors=dataclasses.replace(
        preset.sensors, noise_seed=preset.sensors.noise_seed + 1))
    groups = {"cases": [Rig("ideal"), preset], "seed": [other],
              "phase": [Rig("100 deg", path_phase_error=100.0, identify=False)]}
    return measure(groups, preset, RigParameters(), workers=2, log=lambda *_: None)


def test_b_reduces_the_whine_on_the_preset_down_to_the_accelerometers_floor(study) -> None:
    att, at_floor = study.attenuation("preset", "B", WHINE)
    print(f"\nB on the preset, y_g'' at orders 1-3: {np.round(att, 1)} dB, at the floor "
          f"{at_floor}")
    assert np.all(att >= 10.0)
    # The limit is the floor the accelerometers' density implies in an order bin.
    segment = SEGMENT_PERIODS / RigParameters().mesh_frequency
    floor = noise_floor(study.preset.sensors.accelerometer_noise_density, segment)
    measured = study.runs["preset", "baseline"].levels[WHINE].floor
    print(f"floor of an order bin: measured {measured:.3e}, from the density {floor:.3e}")
    assert abs(20 * np.log10(measured / floor)) < 1.0
    assert np.all(at_floor)


def test_another_seed_gives_the_same_attenuation_within_1_db(study) -> None:
    """Each controller's own error and B's whine: the relevant signals. (The others,
    e.g. C's y_g'' 2.4x above the floor, differ by about 1 dB: the noise left in a
    residual just above the floor.) D's estimate within 2.5 dB (measured 1.9 dB at order
    2): its noise is the accelerometers' twice integrated, far from white, so the floor
    taken from the bins between the orders is not the floor at them, and a residual near
    it varies with the seed unflagged."""
    worst = {}
    for c, label in [*OWN.items(), ("B", WHINE)]:
        a, _ = study.attenuation("preset", c, label)
        b, _ = study.attenuation("preset, next seed", c, label)
        print(f"\n{c} {label}: {np.round(a, 2)} / {np.round(b, 2)} dB", end="")
        worst[c] = max(worst.get(c, 0.0), float(np.max(np.abs(a - b))))
    print(f"\nlargest difference between two seeds: {worst}")
    assert max(v for c, v in worst.items() if c != "D") <= 1.0
    assert worst["D"] <= 2.5


def test_a_phase_error_past_90_deg_is_detected_and_faded(study) -> None:
    for c in CONTROLLER_NAMES:
        assert study.runs["100 deg", c].diverged, c
        assert not study.runs["ideal", c].diverged
        assert study.runs["ideal", c].convergence is not None
        assert study.runs["100 deg", c].convergence is None


def test_the_report_holds_the_tables_of_what_ran(study) -> None:
    text = report(study)
    assert text.startswith("# Robustness")
    assert "| preset | " in text and "| ideal | " in text
    assert "diverged: detected, faded" in text
    assert "Largest difference between the two draws" in text
    assert "## Encoder resolution" not in text  # not run here


def test_robustness_refuses_a_used_directory_and_bad_workers(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "x").write_text("")
    assert cli_main(["robustness", "--out", str(tmp_path)]) != 0
    assert "not an empty directory" in capsys.readouterr().err
    assert cli_main(["robustness", "--out", str(tmp_path / "new"), "--workers", "0"]) != 0
    assert "--workers 0" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_the_quantisation_floor_is_a_white_count_error_differenced_twice() -> None:
    """A uniform error of one count step q, differenced twice over T^2 as the DAQ does:
    its level in the order bins at 200 / 400 / 600 Hz is quantisation_floor's closed form
    (16 sin^4(pi f T) of the white error's density, Hann's 1.5 bins) within 10 %; the
    band's mean q^2 / (2 T^4) would overstate it by 25-44 dB."""
    rate, teeth, counts = 10_000.0, 70, 2**20
    q, period = 2 * np.pi / counts, 1 / rate
    rng = np.random.default_rng(7)
    error = rng.uniform(-q / 2, q / 2, 300_000)
    alpha = np.diff(error, 2) / period**2
    theta = 2 * np.pi * 200 / teeth * np.arange(len(alpha)) / rate
    levels = analysis.order_levels(theta, alpha, teeth, segment_periods=SEGMENT_PERIODS)
    predicted = [quantisation_floor(counts, period, 200.0 * h, SEGMENT_PERIODS / 200.0)
                 for h in (1, 2, 3)]
    print(f"\nmeasured {levels.measured}, predicted {np.array(predicted)}")
    np.testing.assert_allclose(levels.measured, predicted, rtol=0.10)
