"""Harmonic FxLMS against a synthetic LTI secondary path with a known delay."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController, step_size_bound
from gear_whine_ros.control.secondary_path import SecondaryPath, load_secondary_path
from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.core.resources import secondary_path_file

RATE = 10_000.0
DT = 1.0 / RATE
TEETH = 70
MESH_HZ = 200.0
SPEED = 2 * math.pi * MESH_HZ / TEETH  # gear speed [rad/s]
FIR = np.array([0.0, 0.0, 0.0, 0.8, -0.3, 0.15])  # three samples of pure delay, then dynamics


def fir_response(f: np.ndarray) -> np.ndarray:
    """S(f) of the FIR path, exactly: sum_i s_i exp(-j 2 pi f i T)."""
    i = np.arange(len(FIR))
    return np.exp(-2j * np.pi * np.outer(f, i) * DT) @ FIR


def table(step_hz: float = 10.0) -> SecondaryPath:
    f = np.arange(50.0, 1000.0 + step_hz, step_hz)
    return SecondaryPath(f, fir_response(f), "gear_bearing_loa", source="synthetic FIR")


def run(controller: FxlmsController, seconds: float, disturbance) -> np.ndarray:
    n = round(seconds * RATE)
    y = np.zeros(n)
    e = np.zeros(n)
    for k in range(n):
        theta = SPEED * k * DT
        past = y[max(0, k - len(FIR) + 1) : k + 1][::-1]
        e[k] = disturbance(theta) + FIR[: len(past)] @ past
        y[k] = controller.update(theta, SPEED, e[k])
    return e


def tone(x: np.ndarray, order: int, periods: int = 20) -> float:
    """Amplitude of mesh order `order` over the last whole mesh periods."""
    n = round(periods * RATE / MESH_HZ)
    spectrum = np.fft.rfft(x[-n:]) / n * 2
    return float(np.abs(spectrum[order * periods]))


def test_cancels_a_tone_by_40_db() -> None:
    ctrl = FxlmsController(FxlmsConfig(harmonics=(1, 2, 3), step_size=40.0), table(), DT,
                           TEETH, MESH_HZ)
    ctrl.enabled = True

    def d(theta: float) -> float:
        phase = TEETH * theta
        return 2.0 * np.cos(phase + 0.3) + 0.7 * np.sin(2 * phase) + 0.4 * np.cos(3 * phase + 1)

    e = run(ctrl, 1.0, d)
    for order, amplitude in ((1, 2.0), (2, 0.7), (3, 0.4)):
        attenuation = 20 * np.log10(amplitude / tone(e, order))
        print(f"order {order}: {attenuation:.1f} dB")
        assert attenuation >= 40.0


def _kernel_filtered_reference(speed: float, n: int) -> np.ndarray:
    """x'_c and x'_s as the compiled update uses them: one step from zero weights with
    e = -1 moves each weight by exactly kappa_h dt x' (eq. 20)."""
    ctrl = FxlmsController(FxlmsConfig(harmonics=(2,), step_size=10.0), table(), DT, TEETH,
                           MESH_HZ)
    ctrl.enabled = True
    k = 10.0 / abs(table()(2 * TEETH * speed / (2 * np.pi))) ** 2 * DT
    out = np.zeros((n, 2))
    for i in range(n):
        ctrl.weights[:] = 0.0
        ctrl.update(speed * i * DT, speed, -1.0)
        out[i] = ctrl.weights / k
    return out


def test_table_filtered_reference_equals_the_convolution() -> None:
    # Order 2 at 400 Hz (a table frequency): the kernel's x' equals the reference
    # convolved with the FIR path, once the FIR's memory is filled.
    n = 400
    x = _kernel_filtered_reference(SPEED, n)
    phase = 2 * TEETH * SPEED * np.arange(n) * DT
    for column, reference in ((0, np.cos(phase)), (1, np.sin(phase))):
        convolved = np.convolve(reference, FIR)[:n]
        np.testing.assert_allclose(x[len(FIR):, column], convolved[len(FIR):], atol=1e-9)
    # Between table points (405 Hz) linear interpolation is close, not exact.
    speed = 2 * np.pi * 202.5 / TEETH
    x = _kernel_filtered_reference(speed, n)
    phase = 2 * TEETH * speed * np.arange(n) * DT
    convolved = np.convolve(np.sin(phase), FIR)[:n]
    error = np.abs(x[len(FIR):, 1] - convolved[len(FIR):])
    assert 1e-6 < error.max() < 0.01 * np.abs(convolved).max()


def test_nan_sample_holds_weights_and_output() -> None:
    ctrl = FxlmsController(FxlmsConfig(), table(), DT, TEETH, MESH_HZ)
    ctrl.enabled = True
    run(ctrl, 0.05, lambda theta: np.cos(TEETH * theta))
    weights, output = ctrl.weights.copy(), ctrl.output
    for bad in ((np.nan, SPEED, 1.0), (0.1, np.inf, 1.0), (0.1, SPEED, np.nan)):
        y = ctrl.update(*bad)
        assert y == output
        assert np.isfinite(y)
        np.testing.assert_array_equal(ctrl.weights, weights)
    assert ctrl.invalid_samples == 3


def test_divergence_freezes_and_ramps_to_zero() -> None:
    # A secondary-path estimate with the wrong sign makes LMS diverge.
    wrong = table()
    wrong = SecondaryPath(wrong.frequency, -wrong.gain, wrong.error_signal)
    ctrl = FxlmsController(FxlmsConfig(step_size=80.0, output_limit=1.0), wrong, DT, TEETH,
                           MESH_HZ)
    ctrl.enabled = True
    e = run(ctrl, 1.0, lambda theta: np.cos(TEETH * theta))
    assert ctrl.diverged
    assert ctrl.output == 0.0  # faded out
    assert np.all(np.isfinite(e))
    frozen = ctrl.weights.copy()
    run(ctrl, 0.05, lambda theta: np.cos(TEETH * theta))
    np.testing.assert_array_equal(ctrl.weights, frozen)  # the weights stay frozen


def test_output_pinned_at_the_limit_counts_as_divergence() -> None:
    # A disturbance the limited output cannot cancel keeps the output at its limit.
    ctrl = FxlmsController(FxlmsConfig(step_size=40.0, output_limit=0.5), table(), DT, TEETH,
                           MESH_HZ)
    ctrl.enabled = True
    run(ctrl, 0.5, lambda theta: 10.0 * np.cos(TEETH * theta))
    assert ctrl.diverged
    assert ctrl.output == 0.0


def test_dead_sensor_fades_the_held_output() -> None:
    ctrl = FxlmsController(FxlmsConfig(), table(), DT, TEETH, MESH_HZ)
    ctrl.enabled = True
    run(ctrl, 0.1, lambda theta: np.cos(TEETH * theta))
    held = ctrl.output
    assert held != 0.0
    outputs = [ctrl.update(np.nan, SPEED, 1.0) for _ in range(49)]
    assert outputs == [held] * 49  # a glitch: hold
    outputs = [ctrl.update(np.nan, SPEED, 1.0) for _ in range(1000)]
    assert outputs[-1] == 0.0 and np.all(np.isfinite(outputs))


def test_disabled_controller_outputs_zero() -> None:
    ctrl = FxlmsController(FxlmsConfig(), table(), DT, TEETH, MESH_HZ)
    assert ctrl.update(0.1, SPEED, 5.0) == 0.0
    assert not np.any(ctrl.weights)


def test_step_size_over_the_bound_is_refused() -> None:
    bound = step_size_bound(MESH_HZ, table())
    assert 0.9 * MESH_HZ / 2 < bound <= MESH_HZ / 2  # this FIR is flat enough below 200 Hz
    with pytest.raises(ParameterError, match=rf"'step_size' = 150 1/s .* \(0, {bound:.3g}\]"):
        FxlmsController(FxlmsConfig(step_size=150.0), table(), DT, TEETH, MESH_HZ)


def test_bound_shrinks_where_the_path_is_large_below_the_orders() -> None:
    f = np.arange(50.0, 1010.0, 10.0)
    velocity_like = SecondaryPath(f, 10.0 / f + 0j, "gear_angular_velocity")  # |S| ~ 1/f
    ratio = (10.0 / 600.0) / (10.0 / 50.0)
    assert step_size_bound(MESH_HZ, velocity_like) == pytest.approx(MESH_HZ / 2 * ratio**0.5)


def test_table_must_cover_the_orders_and_match_the_signal() -> None:
    short = SecondaryPath(np.array([50.0, 450.0]), np.array([1.0, 1.0 + 0j]),
                          "gear_bearing_loa", source="secondary path short.csv")
    with pytest.raises(InputFileError, match=r"short\.csv: covers 50-450 Hz, .* need 600 Hz"):
        FxlmsController(FxlmsConfig(), short, DT, TEETH, MESH_HZ)
    with pytest.raises(InputFileError, match="is for error signal 'gear_bearing_loa'"):
        FxlmsController(FxlmsConfig(error_signal="pinion_angular_acceleration"), table(), DT,
                        TEETH, MESH_HZ)


def test_a_path_error_rotates_and_scales_the_controllers_model_only() -> None:
    path = table()
    erred = FxlmsController(FxlmsConfig(path_gain_error=2.0, path_phase_error=30.0), path,
                            DT, TEETH, MESH_HZ)
    model = erred.table_re + 1j * erred.table_im
    np.testing.assert_allclose(model, path.gain * 2.0 * np.exp(1j * math.radians(30.0)))
    np.testing.assert_array_equal(erred.path.gain, path.gain)  # the table itself kept
    exact = FxlmsController(FxlmsConfig(), path, DT, TEETH, MESH_HZ)
    np.testing.assert_array_equal(exact.table_re + 1j * exact.table_im, path.gain)


@pytest.mark.parametrize("phase, converges", [(60.0, True), (120.0, False)])
def test_a_phase_error_within_90_deg_still_cancels_and_beyond_is_detected(
        phase: float, converges: bool) -> None:
    c = FxlmsController(FxlmsConfig(harmonics=(1,), step_size=20.0, path_phase_error=phase),
                        table(), DT, TEETH, MESH_HZ)
    c.enabled = True
    e = run(c, 2.0, lambda th: math.cos(TEETH * th))
    if converges:
        assert not c.diverged and tone(e, 1) < 0.01  # 40 dB down from the unit tone
    else:
        assert c.diverged and c.output == 0.0  # frozen, faded out


def test_bad_options_are_refused() -> None:
    for kwargs in ({"harmonics": ()}, {"harmonics": (0,)}, {"harmonics": (1, 1)},
                   {"step_size": -1.0}, {"error_signal": "nope"}, {"leakage": -1.0},
                   {"path_gain_error": 0.0}, {"path_gain_error": float("nan")},
                   {"path_phase_error": 181.0}):
        with pytest.raises(ParameterError):
            FxlmsConfig(**kwargs)


def test_a_speed_profile_must_stay_within_the_table() -> None:
    """The orders over the whole range a speed profile reaches: 100-400 Hz of mesh needs
    order 3 at 1200 Hz, past the table's 1000 Hz."""
    FxlmsController(FxlmsConfig(), table(), DT, TEETH, 100.0, (100.0, 300.0))
    with pytest.raises(InputFileError, match=r"need 1200 Hz \(the speed profile reaches "
                                             r"mesh 100-400 Hz\)"):
        FxlmsController(FxlmsConfig(), table(), DT, TEETH, 100.0, (100.0, 400.0))


def test_leakage_leaves_its_closed_form_residual() -> None:
    """One order, exact path model: the averaged weight obeys dW/dt = -lambda W -
    (kappa / 2) E / S, so the residual settles at E / D = lambda / (lambda + kappa / 2):
    with kappa 40 1/s and lambda 2 1/s, 1 / 11 (20.8 dB), not zero."""
    kappa, leak = 40.0, 2.0
    ctrl = FxlmsController(FxlmsConfig(harmonics=(1,), step_size=kappa, leakage=leak),
                           table(), DT, TEETH, MESH_HZ)
    ctrl.enabled = True
    e = run(ctrl, 1.0, lambda theta: np.cos(TEETH * theta))
    residual = tone(e, 1)
    print(f"\nresidual with leakage: {residual:.4f} (closed form {leak / (leak + kappa / 2):.4f})")
    assert residual == pytest.approx(leak / (leak + kappa / 2), rel=0.03)
    assert not ctrl.diverged


def test_a_weight_that_is_not_finite_freezes_zeroes_and_fades() -> None:
    """The third trigger (beside growth and saturation): a non-finite weight, e.g. from a
    corrupted state, gives no NaN at the output; the weights are zeroed and frozen."""
    ctrl = FxlmsController(FxlmsConfig(), table(), DT, TEETH, MESH_HZ)
    ctrl.enabled = True
    run(ctrl, 0.05, lambda theta: np.cos(TEETH * theta))
    ctrl.weights[2] = np.inf
    y = ctrl.update(0.1, SPEED, 0.5)
    assert ctrl.diverged and y == 0.0
    np.testing.assert_array_equal(ctrl.weights, 0.0)
    assert ctrl.update(0.2, SPEED, 0.5) == 0.0


def test_the_phase_speed_is_the_filtered_speed_not_the_wobbling_sample() -> None:
    """A drive extrapolates the reference's phase over a block with phase_speed: the
    sampled speed's 1 % wobble at the mesh frequency is filtered out (to 0.1 %), and in a
    100 Hz/s run-up the filter's lag is put back (within 0.1 % of the true speed)."""
    path = load_secondary_path(secondary_path_file("gear_bearing_loa", True))
    teeth, period = 70, 1e-4
    c = FxlmsController(FxlmsConfig(), path, period, teeth, 200.0, (150.0, 250.0))
    c.enabled, c.adapting = True, False
    theta, worst_wobble, worst_ramp = 0.0, 0.0, 0.0
    for k in range(20_000):
        t = k * period
        mesh = 200.0 if k < 10_000 else 200.0 + 100.0 * (t - 1.0)
        true = 2 * math.pi * mesh / teeth
        sampled = true * (1 + 0.01 * math.sin(2 * math.pi * mesh * t))
        theta += sampled * period
        c.update(theta, sampled, 0.0)
        error = abs(c.phase_speed(sampled) / true - 1)
        if 5_000 <= k < 10_000:
            worst_wobble = max(worst_wobble, error)
        elif k >= 15_000:
            worst_ramp = max(worst_ramp, error)
    assert worst_wobble < 1e-3 and worst_ramp < 1e-3, (worst_wobble, worst_ramp)
