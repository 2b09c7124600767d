"""Controller what-if: the FxLMS open loop over a bag against the closed-loop run.

Short runs: the controller switches on at 0.2 s, the steady window is 1.2-1.7 s (by
analysis.steady_window's rules), so both bags take about a second to make. The
prediction is checked in both transports (blocks: the coefficients take effect at the
block's end; samples: a ripple sample per tick), each against its own closed loop.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.contract.topics import ENCODER, JOINT_NAMES
from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.observer import Observer
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies import analysis, whatif
from gear_whine_ros.studies.whatif_report import format_table

pytestmark = pytest.mark.slow  # closed-loop runs to compare the what-if with

SIGNAL = "gear_bearing_loa"  # controller B's error signal, y_g'' (y_g_ddot)
CONTROL_START = 0.2  # [s]
DURATION = 1.7  # [s]


@pytest.fixture(scope="module", params=["blocks", "samples"])
def transport(request: pytest.FixtureRequest) -> Transport:
    # Blocks of 10 (a 1 kHz speed loop): at 20 the rig's floor is set by the speed loop
    # (its 500 Hz rate folds orders 2 and 3 onto 100 Hz), which the what-if leaves out.
    return Transport(request.param, 10)


@pytest.fixture(scope="module")
def path(transport: Transport):
    return load_secondary_path(secondary_path_file(SIGNAL, transport.blocks))


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory, path, transport: Transport
         ) -> tuple[Path, Path]:
    """A baseline bag and a closed-loop controller-B bag of the same rig."""
    root = tmp_path_factory.mktemp("whatif")
    simulate(RigParameters(), DURATION, out=root / "baseline", progress=False,
             transport=transport)
    control = Control(FxlmsConfig(error_signal=SIGNAL), path, start_time=CONTROL_START)
    simulate(RigParameters(), DURATION, out=root / "b", progress=False, control=control,
             transport=transport)
    return root / "baseline", root / "b"


@pytest.fixture(scope="module")
def recs(bags) -> tuple[whatif.Recording, whatif.Recording]:
    return tuple(whatif.read_recording(bag, SIGNAL) for bag in bags)


@pytest.fixture(scope="module")
def loaded(bags) -> tuple[analysis.BagData, analysis.BagData]:
    return tuple(analysis.load(bag) for bag in bags)


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small baseline bag for the error messages (read fast)."""
    bag = tmp_path_factory.mktemp("short") / "bag"
    simulate(RigParameters(), 0.6, out=bag, progress=False)
    return bag


def closed_loop_db(loaded, window: tuple[float, float]) -> np.ndarray:
    """Controller B's attenuation of y_g'' at orders 1-3, as `gear-whine analyze` measures."""
    base, b = (analysis.analyse(data, *window) for data in loaded)
    return 20 * np.log10(base.orders["y_g_ddot"] / b.orders["y_g_ddot"])


def predicted_db(w: whatif.WhatIf) -> np.ndarray:
    return np.array([o.attenuation_db for o in w.orders])


def test_whatif_on_the_baseline_predicts_the_closed_loop_b(recs, loaded, path,
                                                          transport) -> None:
    rec, b = recs
    w = whatif.what_if(rec, FxlmsConfig(error_signal=SIGNAL), path, CONTROL_START,
                       transport=transport)
    assert w.window == pytest.approx((1.2, 1.7))
    assert analysis.steady_window(loaded[1]) == pytest.approx(w.window)
    predicted, closed = predicted_db(w), closed_loop_db(loaded, w.window)
    print(f"\n{transport.transport}, steady window: what-if {np.round(predicted, 1)} dB, "
          f"closed loop {np.round(closed, 1)} dB")
    # Order 1 within 3 dB. Orders 2-3 sit at the FxLMS's own floor in both (80-95 dB,
    # set by the table being read at the wobbling speed, test below); the rig's
    # ripple adds to that wobble, so the closed loop's floor is higher by up to 6 dB.
    assert abs(predicted[0] - closed[0]) < 3.0
    assert np.all(predicted[1:] > 80.0) and np.all(closed[1:] > 80.0)
    assert np.all(np.abs(predicted[1:] - closed[1:]) < 7.0)
    assert w.diverged_at is None and w.at_limit == 0.0
    # While converging (20-25 dB) the prediction holds within 3 dB at every order.
    early = whatif.what_if(rec, FxlmsConfig(error_signal=SIGNAL), path, CONTROL_START,
                           start=0.4, end=0.5, transport=transport)
    np.testing.assert_allclose(predicted_db(early), closed_loop_db(loaded, (0.4, 0.5)),
                               atol=3.0)
    # Convergence: the design's time constant 2 / kappa = 0.1 s puts -20 dB at
    # 0.1 ln(10) = 0.23 s; the closed loop's (same measure) within two 10 ms blocks.
    on = slice(round(CONTROL_START / rec.period), None)
    times, residual = whatif.residual_envelope(b.time[on], b.theta_gear[on], 70,
                                               rec.error[on], b.error[on], (1, 2, 3))
    for i, o in enumerate(w.orders):
        assert o.convergence_time == pytest.approx(0.1 * math.log(10), abs=0.02)
        closed_time = whatif.settled(times, residual[:, i], CONTROL_START)
        assert o.convergence_time == pytest.approx(closed_time, abs=0.021)


def test_the_floor_is_the_controllers_table_read_at_the_wobbling_speed(recs, path,
                                                                      transport) -> None:
    rec = recs[0]
    floors = [predicted_db(whatif.what_if(rec, FxlmsConfig(speed_filter_hz=hz), path,
                                          CONTROL_START, transport=transport))
              for hz in (5.0, 1.0)]
    # Lower by 14 dB in a 2.5 s run; here orders 2-3 are still converging towards it
    # (with blocks a little slower: order 2 gains 5.9 dB at 1.7 s).
    assert np.all(floors[1] > floors[0] + 5.0), floors


def test_whatif_on_the_controlled_bag_estimates_the_disturbance(recs, path,
                                                                transport) -> None:
    base = whatif.what_if(recs[0], FxlmsConfig(), path, CONTROL_START, transport=transport)
    rec = recs[1]
    assert rec.control_start == pytest.approx(CONTROL_START, abs=rec.period)
    # Switches on where the recorded one did.
    w = whatif.what_if(rec, FxlmsConfig(), path, transport=transport)
    # d from the recorded error minus the table's response to the recorded ripple: the
    # baseline within 0.6 dB (the rest: the rig's response at other orders).
    np.testing.assert_allclose([20 * math.log10(a.disturbance / b.disturbance)
                                for a, b in zip(w.orders, base.orders, strict=True)],
                               0.0, atol=0.6)
    # The same settings predict what the recorded controller did against that d.
    np.testing.assert_allclose(predicted_db(w), [o.recorded_attenuation_db for o in w.orders],
                               atol=1.5)
    assert 0.0 < w.unmodelled_ripple < 0.2  # weight jitter beyond the table's orders


def test_a_ripple_held_at_its_limit_is_reported_diverged(recs, path, transport) -> None:
    # 0.3 N m cannot cancel orders 2-3 (0.37 and 0.44 N m): the output sits at the
    # limit, the controller freezes and fades its ripple out, so nothing is attenuated.
    w = whatif.what_if(recs[0], FxlmsConfig(output_limit=0.3), path, CONTROL_START,
                       transport=transport)
    assert w.diverged_at is not None and CONTROL_START < w.diverged_at < 1.0
    assert w.at_limit > 0.0
    np.testing.assert_allclose(predicted_db(w), 0.0, atol=1e-9)
    assert "DIVERGED at" in format_table(w)


def test_observer_steps_like_the_whatif(recs, path, transport) -> None:
    """The node's observer and the command's loop are the same computation."""
    rec = recs[0]
    w = whatif.what_if(rec, FxlmsConfig(), path, control_start=float(rec.time[0]),
                       transport=transport)
    controller = FxlmsController(FxlmsConfig(), path, rec.period, 70, 200.0)
    controller.enabled = True
    observer = Observer(controller)
    ticks = np.round(rec.time / rec.period).astype(int)
    if transport.blocks:
        ripple = [observer.update_in_block(rec.theta_gear[k], rec.gear_speed[k],
                                           rec.error[k], ticks[k] % transport.block_size == 0)
                  [0] for k in range(2000)]
    else:
        ripple = [observer.update(rec.theta_gear[k], rec.gear_speed[k], rec.error[k])[0]
                  for k in range(2000)]
    np.testing.assert_array_equal(ripple, w.ripple[:2000])
    assert np.any(w.ripple[:2000] != 0.0)


def test_cli_prints_the_table_and_writes_the_figure(bags, tmp_path, capsys) -> None:
    out = tmp_path / "fig"
    code = cli_main(["whatif", str(bags[0]), "--controller", "B", "--step-size", "40",
                     "--harmonics", "2", "3", "--control-start", "0.2", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "orders 2 3, step 40 1/s" in text and "window 1.200-1.700 s" in text
    assert "other signals: not predicted" in text
    assert (out / "whatif.png").stat().st_size > 10_000


def one_line_error(capsys, argv: list[str], *needles: str) -> None:
    code = cli_main(argv)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("gear-whine: error: "), lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_step_size_beyond_the_bound_is_one_line(short_bag, capsys) -> None:
    one_line_error(capsys, ["whatif", str(short_bag), "--step-size", "500"],
                   "'step_size' = 500", "(0, 100] 1/s")


def test_harmonics_out_of_range_are_one_line(short_bag, capsys) -> None:
    one_line_error(capsys, ["whatif", str(short_bag), "--harmonics", "6"],
                   "covers 50-1000 Hz", "1200 Hz")
    one_line_error(capsys, ["whatif", str(short_bag), "--harmonics", "0", "2"],
                   "'harmonics'", "[1, 50]")


def test_window_and_control_start_outside_the_bag_are_one_line(short_bag, capsys) -> None:
    one_line_error(capsys, ["whatif", str(short_bag), "--control-start", "9"],
                   "control start 9", "outside the bag")
    one_line_error(capsys, ["whatif", str(short_bag), "--start", "0.5", "--end", "3"],
                   "outside the bag")


def test_missing_error_topic_is_one_line(tmp_path, capsys) -> None:
    bag = tmp_path / "encoder_only"
    msgtype = ENCODER.msgtype
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(ENCODER.name, msgtype, typestore=TYPESTORE)
        t = TYPESTORE.types
        for k in range(1, 201):
            stamp = t["builtin_interfaces/msg/Time"](0, k * 100_000)
            msg = t[msgtype](t["std_msgs/msg/Header"](stamp, ""), list(JOINT_NAMES),
                             np.zeros(4), np.zeros(4), np.zeros(0))
            writer.write(conn, k * 100_000, TYPESTORE.serialize_cdr(msg, msgtype))
    one_line_error(capsys, ["whatif", str(bag)], "missing topic /rig/gear_bearing/imu")
