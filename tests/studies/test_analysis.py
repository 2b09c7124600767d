"""Bag analysis: order tracking against known signals, window choice, clear errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis


def test_order_tracking_recovers_known_amplitudes_despite_speed_drift() -> None:
    rate, teeth = 10_000.0, 70
    t = np.arange(5000) / rate
    speed = 2 * math.pi * 200 / teeth * (1 + 0.01 * np.sin(2 * math.pi * 3 * t))
    theta = np.cumsum(speed) / rate
    phase = teeth * theta
    x = 2.0 * np.cos(phase + 0.4) + 0.5 * np.sin(2 * phase) + 0.1 * np.cos(3 * phase - 1)
    # Leakage from the record's ends (a fraction of a sample) stays < 2e-4 of the largest.
    np.testing.assert_allclose(analysis.order_amplitudes(theta, x, teeth), [2.0, 0.5, 0.1],
                               atol=4e-4)


def test_averaged_order_levels_take_the_white_noise_floor_out() -> None:
    """Orders of 2.0 / 0.5 / 0.001 in white noise of density G: the floor of an order bin
    is its closed form sqrt(2 G ENBW / segment) (Hann: ENBW 1.5 bins) within 5 %, the
    two strong orders come back within 1 %, the order below the floor reads as the floor
    (a bound), and a tone between the orders does not raise the floor."""
    rate, teeth, density, periods = 10_000.0, 70, 1e-3, 20
    rng = np.random.default_rng(3)
    t = np.arange(60_000) / rate
    theta = 2 * math.pi * 200 / teeth * t
    phase = teeth * theta
    x = (2.0 * np.cos(phase + 0.4) + 0.5 * np.sin(2 * phase) + 0.001 * np.cos(3 * phase)
         + 0.3 * np.cos(1.5 * phase) + density * math.sqrt(rate / 2) * rng.standard_normal(
             len(t)))
    levels = analysis.order_levels(theta, x, teeth, segment_periods=periods)
    floor = math.sqrt(2 * density**2 * 1.5 / (periods / 200.0))
    assert levels.segments == 59
    assert abs(levels.floor / floor - 1) < 0.05
    level, at_floor = levels.level()
    np.testing.assert_allclose(level[:2], [2.0, 0.5], rtol=0.01)
    assert list(at_floor) == [False, False, True] and level[2] == levels.floor


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("a") / "bag"
    simulate(RigParameters(), 1.2, out=path, progress=False)
    return path


def test_analysis_of_a_baseline_bag(bag: Path) -> None:
    data = analysis.load(bag)
    result = analysis.analyse(data)
    assert result.window == pytest.approx((0.7, 1.2))
    assert result.mesh_frequency == pytest.approx(200.0, rel=1e-4)
    assert result.transmission_error_pp == pytest.approx(1.95e-6, rel=0.05)
    assert result.friction_loss_mean == pytest.approx(0.97, rel=0.05)
    assert math.isnan(result.ripple_km_correlation)  # no ripple without a controller
    assert "y_g_ddot" in result.table()
    given = analysis.analyse(data, start=0.6, end=0.9)
    assert given.window == (0.6, 0.9)


@pytest.mark.slow
def test_figures_are_written(bag: Path, tmp_path: Path) -> None:
    data = analysis.load(bag)
    written = analysis.figures({"baseline": data}, {"baseline": (0.7, 1.2)}, tmp_path)
    assert [p.name for p in written] == ["psd.png", "time.png"]
    assert all(p.stat().st_size > 10_000 for p in written)


def test_window_outside_the_bag_is_refused(bag: Path) -> None:
    data = analysis.load(bag)
    with pytest.raises(InputFileError, match="outside the bag"):
        analysis.analyse(data, start=2.0, end=3.0)


def test_missing_or_corrupt_bag_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(InputFileError):
        analysis.load(tmp_path / "nothing")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: a bag\n")
    with pytest.raises(InputFileError):
        analysis.load(broken)


def test_a_recording_cut_short_is_analysed_up_to_the_last_common_tick(bag: Path,
                                                                       tmp_path: Path) -> None:
    from gear_whine_ros.bag.bag_reader import read_bag
    from gear_whine_ros.bag.raw_writer import RawBagWriter
    from gear_whine_ros.contract.run_config import RECORDED_BY_NAME

    # As a killed recorder leaves it: each topic ends at a slightly different tick.
    source = read_bag(bag)
    cut = tmp_path / "cut"
    ticks = [t for t in source.topic_names if RECORDED_BY_NAME[t].per_tick]
    with RawBagWriter(cut, tuple(RECORDED_BY_NAME[t] for t in source.topic_names)) as writer:
        for topic in source.topic_names:  # the per-sample topics 0, 7, 14, ... ticks short
            index = source.indices(topic)
            short = 7 * ticks.index(topic) if topic in ticks else 0
            for i in index[: len(index) - short]:
                writer.write(topic, int(source.time_ns[i]), source.data[i])
    with pytest.warns(UserWarning, match="analysed up to"):
        data = analysis.load(cut)
    shortest = len(source.indices(ticks[0])) - 7 * (len(ticks) - 1)
    assert len(data.time) == shortest
    full = analysis.load(bag)
    np.testing.assert_array_equal(data.signals["y_g_ddot"], full.signals["y_g_ddot"][:shortest])


def test_a_recording_with_a_tick_gap_is_refused_naming_it(tmp_path: Path) -> None:
    """Ticks 1001-1100 missing (a chunk a repair left out): order tracking over the gap
    would join unrelated samples, so analyze refuses the bag and says where."""
    from gear_whine_ros.bag.rig_bag import RigBagWriter
    from gear_whine_ros.bag.tick_assembly import Ticks, record_stamps, ticks_batch

    run = simulate(RigParameters(), 0.2, progress=False)
    applied = np.column_stack([run.steady_torque, run.torque_ripple, run.drive_torque])
    stamps = record_stamps(run.time)
    writer = RigBagWriter(tmp_path / "gap")
    for part in (slice(0, 1000), slice(1100, 2000)):
        writer.write(ticks_batch(Ticks(stamps[part], run.rows[part], applied[part],
                                       np.zeros(0, dtype=np.int64), np.zeros((0, 0))),
                                 with_weights=False))
    writer.close()
    with pytest.raises(InputFileError, match=r"the ticks have a gap of 0\.0101 s at "
                                             r"0\.1000 s"):
        analysis.load(tmp_path / "gap")

