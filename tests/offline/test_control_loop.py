"""FxLMS on the gear plant at 10 kHz: attenuation at the mesh orders, recorded weights.

Every test runs in both transports: blocks (the ripple synthesised by the motor from
coefficients sent once per block) and samples (a held ripple sample per tick).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.closed_loop import ERROR_COLUMNS
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport, weights_due
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.whatif import residual_envelope, settled

START = 0.5  # controller on [s]
END = START + 1.5  # "within 1.5 s of enabling"


def order_amplitudes(rows: np.ndarray, column: int, end: float, seconds: float = 0.2
                     ) -> np.ndarray:
    """Orders 1-3 over the last `seconds` before `end`, as `gear-whine analyze` measures."""
    stop = round(end * 10_000)
    window = slice(stop - round(seconds * 10_000), stop)
    return analysis.order_amplitudes(rows[window, kn.O_POS + 1], rows[window, column], 70)


@pytest.fixture(scope="module", params=["blocks", "samples"])
def transport(request: pytest.FixtureRequest) -> Transport:
    return Transport(request.param)


@pytest.fixture(scope="module")
def baseline(transport: Transport) -> np.ndarray:
    return simulate(RigParameters(), END, progress=False, transport=transport).rows


def control_of(signal: str, transport: Transport, start: float = START) -> Control:
    """The controller with the shipped table of its error signal and transport."""
    return Control(FxlmsConfig(error_signal=signal),
                   load_secondary_path(secondary_path_file(signal, transport.blocks)),
                   start_time=start)


def run(controller: str, transport: Transport) -> np.ndarray:
    control = control_of(CONTROLLERS[controller], transport)
    result = simulate(RigParameters(), END, progress=False, control=control,
                      transport=transport)
    assert not result.controller.diverged
    return result.rows


def attenuation_db(baseline: np.ndarray, controlled: np.ndarray, column: int) -> np.ndarray:
    return 20 * np.log10(order_amplitudes(baseline, column, END)
                         / order_amplitudes(controlled, column, END))


def test_controller_b_removes_drive_shaft_loa_vibration(baseline: np.ndarray,
                                                        transport: Transport) -> None:
    rows = run("B", transport)
    att = attenuation_db(baseline, rows, ERROR_COLUMNS["gear_bearing_loa"])
    print(f"B ({transport.transport}): y_g attenuation at orders 1-3, 1.5 s after enabling: "
          f"{np.round(att, 1)} dB")
    # Measured: 34.6 / 58.2 / 64.9 dB in blocks, 63 / 88 / 87 dB in samples.
    assert np.all(att >= 30.0)


@pytest.mark.parametrize("controller", ["A", "C"])
def test_controllers_a_and_c_reduce_their_own_error(baseline: np.ndarray, controller: str,
                                                    transport: Transport) -> None:
    column = ERROR_COLUMNS[CONTROLLERS[controller]]
    att = attenuation_db(baseline, run(controller, transport), column)
    print(f"{controller} ({transport.transport}): own error attenuation at orders 1-3: "
          f"{np.round(att, 1)} dB")
    assert np.all(att >= 55.0)  # measured: 61-85 dB in blocks, 98-123 dB in samples


def test_controlled_bag_holds_the_weights(tmp_path: Path, transport: Transport) -> None:
    control = control_of(CONTROLLERS["B"], transport, start=0.05)
    bag = tmp_path / "bag"
    result = simulate(RigParameters(), 0.2, out=bag, progress=False, control=control,
                      transport=transport)
    data = read_rig_bag(bag)
    weights = data["/fxlms/weights"]
    assert weights["fields"] == ("w_cos_1", "w_sin_1", "w_cos_2", "w_sin_2", "w_cos_3",
                                 "w_sin_3")
    # After every block holding a tenth tick (samples: every tenth tick).
    n = transport.control_block
    ends = [k for k in range(n, 2001, n) if weights_due(k - n + 1, k)]
    assert len(ends) == (200 if n == 1 else 100)  # blocks of 20: every block
    np.testing.assert_array_equal(weights["time_ns"], np.array(ends) * 100_000)
    np.testing.assert_array_equal(weights["data"], result.weights)
    ripple = data["/drive/torque_ripple"]["wrench.torque.z"]
    np.testing.assert_array_equal(ripple, result.torque_ripple)
    assert np.all(ripple[:499] == 0.0) and np.any(ripple[600:] != 0.0)
    np.testing.assert_allclose(data["/drive/torque"]["wrench.torque.z"],
                               result.steady_torque + result.torque_ripple)


def test_controller_a_with_the_gear_velocity_error(baseline: np.ndarray,
                                                   transport: Transport) -> None:
    # The paper's text gives A the gear's angular velocity: DC removed, step within the
    # bound that the velocity's large low-frequency gain imposes (32 1/s).
    signal = "gear_angular_velocity"
    result = simulate(RigParameters(), END, progress=False,
                      control=control_of(signal, transport), transport=transport)
    assert not result.controller.diverged
    att = attenuation_db(baseline, result.rows, ERROR_COLUMNS[signal])
    print(f"A (velocity): own error attenuation at orders 1-3: {np.round(att, 1)} dB")
    assert np.all(att >= 50.0)  # measured: 56-76 dB in blocks, 114-121 dB in samples
    assert np.abs(result.torque_ripple).max() < 5.0  # no limit cycle at the output limit


@pytest.mark.parametrize("phase", [60.0, 120.0])
def test_a_wrong_secondary_path_phase_converges_within_90_deg_and_is_caught_beyond(
        baseline: np.ndarray, transport: Transport, phase: float) -> None:
    """B with its table's phase off by `phase` at every order: 60 deg still converges
    (slower: the gradient's projection is cos 60 = 0.5 of the true one), 120 deg drives
    the weights away, which the controller detects, freezes and fades out."""
    signal = CONTROLLERS["B"]
    path = load_secondary_path(secondary_path_file(signal, transport.blocks))
    control = Control(FxlmsConfig(error_signal=signal, path_phase_error=phase), path,
                      start_time=START)
    result = simulate(RigParameters(), END, progress=False, control=control,
                      transport=transport)
    att = attenuation_db(baseline, result.rows, ERROR_COLUMNS[signal])
    print(f"B ({transport.transport}) with the path's phase off by {phase:g} deg: "
          f"{np.round(att, 1)} dB, diverged {result.controller.diverged}")
    if phase < 90.0:
        # Measured 41-59 dB in blocks, 56-65 dB in samples (the README's figures).
        assert not result.controller.diverged and np.all(att >= 35.0)
    else:
        assert result.controller.diverged
        assert result.torque_ripple[-1] == 0.0  # faded out: the rig back at its baseline
        assert np.all(np.abs(att) < 1.0)


@pytest.mark.parametrize("controller", ["A", "B", "C"])
def test_a_load_step_is_held_and_the_fxlms_reconverges(controller: str) -> None:
    """Load 10 -> 30 N m at 2 s at constant speed (block transport): every order of the
    controller's own error is back below -20 dB against the uncontrolled twin within
    0.5 s, and the speed (a mesh period's mean) stays within 1 % of the set point."""
    signal = CONTROLLERS[controller]
    column = ERROR_COLUMNS[signal]
    params = RigParameters(load_torque=10.0, load_profile="steps:2.0=30")
    control = Control(FxlmsConfig(error_signal=signal),
                      load_secondary_path(secondary_path_file(signal, True)), start_time=0.5)
    run = simulate(params, 3.0, progress=False, control=control)
    twin = simulate(params, 3.0, progress=False)
    on = run.time >= 0.5
    times, residual = residual_envelope(run.time[on], run.rows[on, kn.O_POS + 1], 70,
                                        twin.rows[on, column], run.rows[on, column], (1, 2, 3))
    after = times >= 2.0
    again = [settled(times[after], residual[after, i], 2.0) for i in range(3)]
    mesh = np.convolve(run.rows[:, kn.O_VEL + 1], np.ones(50) / 50, "valid") * 70 / (2 * np.pi)
    dip = float(np.max(np.abs(mesh[run.time[49:] > 1.0] / 200.0 - 1.0)))
    print(f"\n{controller}: below -20 dB again after {again} s; speed within {100 * dip:.2f} %")
    assert all(t is not None and t <= 0.5 for t in again)
    assert dip < 0.01
