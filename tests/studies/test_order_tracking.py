"""order_tracking: order amplitudes along a speed sweep against known signals, the twin
comparison, and the run-up the rig is asked for (B on y_g'', mesh 100 -> 300 Hz)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis, order_tracking
from gear_whine_ros.studies.analysis import SIGNALS, BagData

pytestmark = pytest.mark.slow  # run-ups of seconds

RATE, TEETH = 10_000.0, 70


def _sweep(scale: float = 1.0, seconds: float = 4.0) -> BagData:
    """A run-up 100 -> 300 Hz of mesh with orders of known, speed-dependent amplitude:
    order h has h * f_mesh / 100 (times `scale` for order 2)."""
    t = np.arange(round(seconds * RATE)) / RATE
    mesh = 100.0 + 200.0 * t / seconds
    speed = 2 * math.pi * mesh / TEETH
    theta = np.cumsum(speed) / RATE
    phase = TEETH * theta
    x = sum((h * mesh / 100.0) * (scale if h == 2 else 1.0) * np.cos(h * phase + 0.3 * h)
            for h in (1, 2, 3))
    signals = {label: x for label, *_ in SIGNALS}
    zeros = np.zeros(len(t))
    return BagData(t, theta, speed, signals, {}, zeros, zeros, TEETH, RATE)


def test_order_cuts_recover_known_amplitudes_along_a_run_up() -> None:
    d = _sweep()
    assert order_tracking.is_non_stationary(d)
    track = order_tracking.order_track(d)
    expected = np.outer(track.mesh_frequency / 100.0, [1, 2, 3])
    # Within a block the speed and the amplitudes move 0.5 %: leakage between the
    # orders stays below 2 %.
    np.testing.assert_allclose(np.abs(track.phasors["y_g_ddot"]), expected, rtol=0.02)
    np.testing.assert_allclose(track.rpm, track.mesh_frequency * 60 / TEETH)


def test_the_twin_comparison_gives_the_attenuation_per_order_and_band() -> None:
    base, controlled = _sweep(), _sweep(scale=0.1)
    att = order_tracking.attenuation_vs_speed(order_tracking.order_track(controlled),
                                              order_tracking.order_track(base), "y_g_ddot")
    np.testing.assert_allclose(att.sweep, [0.0, 20.0, 0.0], atol=0.05)
    np.testing.assert_allclose(att.by_band[:, 1], 20.0, atol=0.05)
    assert att.bands[0] == 140.0 and np.all(np.diff(att.bands) == order_tracking.BAND_HZ)
    text = order_tracking.table(att)
    assert "< 10 dB at order 1, 3" in text and "whole sweep" in text
    with pytest.raises(InputFileError, match="not twins"):
        shifted = _sweep(seconds=4.4)
        order_tracking.attenuation_vs_speed(order_tracking.order_track(controlled),
                                            order_tracking.order_track(shifted), "y_g_ddot")


def test_the_tracking_estimate_is_the_moving_phasor_over_the_time_constant() -> None:
    """The synthetic orders grow as the mesh frequency, 50 Hz/s: |dD/dt| / |D| is
    50 / f_mesh, so at 200 Hz a 0.1 s loop can reach -20 log10(0.1 * 0.25) = 32.0 dB."""
    track = order_tracking.order_track(_sweep())
    at = np.argmin(np.abs(track.mesh_frequency - 200.0))
    bound = order_tracking.tracking_estimate(track, "y_g_ddot", 0.1, track.time[at : at + 1])
    # Order 3 to 0.1 dB; orders 1-2 carry the leakage of the stronger orders (2 %, turning
    # from block to block), which moves their phasors too: within 1.5 dB.
    np.testing.assert_allclose(bound[0], 32.04, atol=1.5)
    assert abs(bound[0][2] - 32.04) < 0.1


@pytest.fixture(scope="module")
def run_up(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Mesh 100 -> 300 Hz over 10 s at 20 N m, uncontrolled and with B from the start."""
    out = tmp_path_factory.mktemp("run_up")
    params = RigParameters(speed_profile="ramp:100:300:10")
    signal = CONTROLLERS["B"]
    control = Control(FxlmsConfig(error_signal=signal),
                      load_secondary_path(secondary_path_file(signal, True)), start_time=0.0)
    simulate(params, 11.0, out=out / "base", progress=False)
    simulate(params, 11.0, out=out / "b", progress=False, control=control)
    return out / "b", out / "base"


def test_b_reduces_the_whine_over_a_run_up(run_up: tuple[Path, Path]) -> None:
    """y_g'' at orders 1-3 after the first second against the uncontrolled run-up: >= 20 dB
    in every 20 Hz band, >= 30 dB over the sweep (measured 30.5 dB and 35.2 / 37.2 / 35.6
    dB: docs/studies.md)."""
    controlled, base = (analysis.load(p) for p in run_up)
    att = order_tracking.attenuation_vs_speed(order_tracking.order_track(controlled),
                                              order_tracking.order_track(base), "y_g_ddot")
    print("\n" + order_tracking.table(att))
    assert np.all(att.sweep >= 30.0)
    assert np.all(att.by_band >= 20.0)


def test_analyze_tracks_the_orders_of_a_run_up_against_its_twin(
        run_up: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    controlled, base = run_up
    assert cli_main(["analyze", str(controlled), "--baseline", str(base), "--out",
                     str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "order tracking: mesh 110" in out and "whole sweep" in out
    assert "tracking estimate at tau 0.1 s" in out
    for name in ("order_cuts", "campbell", "campbell_baseline", "attenuation_vs_speed"):
        assert (tmp_path / f"{name}.png").stat().st_size > 20_000, name


def test_a_steady_run_is_not_order_tracked(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    simulate(RigParameters(), 1.0, out=tmp_path / "bag", progress=False)
    assert not order_tracking.is_non_stationary(analysis.load(tmp_path / "bag"))
    assert cli_main(["analyze", str(tmp_path / "bag")]) == 0
    assert "order tracking: mesh" not in capsys.readouterr().out
