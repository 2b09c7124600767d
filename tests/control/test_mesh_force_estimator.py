"""The mesh-force estimate (controller D's virtual sensor): against the bearing equations
in closed form, against the rig's own F_N, and its input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.mesh_force_estimator import MeshForceEstimator
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis

RATE = 10_000.0


def _bearing_acceleration(p: RigParameters, mass: float, force: np.ndarray, t: np.ndarray,
                          f: float, sign: float) -> np.ndarray:
    """The steady response m a + c v + k x = sign F of a harmonic force F = cos(2 pi f t)."""
    w = 2 * math.pi * f
    z = -mass * w**2 + 1j * w * p.bearing_damping_y + p.bearing_stiffness_y
    return np.real(sign * (-w**2) / z * np.exp(1j * w * t))


@pytest.mark.parametrize("f", [100.0, 200.0, 600.0])
def test_a_harmonic_force_comes_back_from_the_two_bearings(f: float) -> None:
    """Within 2 % in amplitude (the trapezoidal integrators' warping, 1.8 % at 600 Hz) and
    3.5 deg in phase from 100 Hz up (the three 2 Hz corners' shift), with a 0.05 m/s^2
    bias on each accelerometer that stays out."""
    p = RigParameters()
    t = np.arange(round(2.0 * RATE)) / RATE
    force = np.cos(2 * math.pi * f * t)
    a_g = _bearing_acceleration(p, p.mass_gear, force, t, f, -1.0) + 0.05
    a_p = _bearing_acceleration(p, p.mass_pinion, force, t, f, +1.0) + 0.05
    estimate = MeshForceEstimator.of_rig(p).series(a_g, a_p)
    late = t >= 1.5
    phasor = 2 * np.mean(estimate[late] * np.exp(-2j * math.pi * f * t[late]))
    assert abs(abs(phasor) - 1.0) < 0.02
    assert abs(math.degrees(np.angle(phasor))) < 3.5
    assert abs(np.mean(estimate[late])) < 0.01  # no bias through the integrators


def test_the_estimate_follows_the_rigs_mesh_force_within_1_db() -> None:
    """The rig uncontrolled at mesh 200 Hz: against /rig/mesh's F_N through the same DAQ
    window, orders 1-3 within 0.3 dB and a vector error below -25 dB (measured 0.18 /
    0.06 / -0.04 dB and -33 / -40 / -34 dB)."""
    p = RigParameters()
    run = simulate(p, 1.5, progress=False)
    estimate = ErrorSource("mesh_force_estimate", p).of_rows(run.rows)
    on = run.time >= 1.0
    phase = p.teeth_gear * run.rows[on, kn.O_POS + 1]
    truth = run.mesh("normal_force_daq")[on]

    def phasors(x: np.ndarray) -> np.ndarray:
        return np.array([2 * np.mean((x - x.mean()) * np.exp(-1j * h * phase))
                         for h in analysis.ORDERS])

    est, ref = phasors(estimate[on]), phasors(truth)
    assert np.all(np.abs(20 * np.log10(np.abs(est) / np.abs(ref))) < 0.3)
    assert np.all(20 * np.log10(np.abs(est - ref) / np.abs(ref)) < -25.0)


def test_a_bad_sample_is_nan_and_leaves_the_state() -> None:
    e = MeshForceEstimator.of_rig(RigParameters())
    e.update(0.1, -0.2)
    state = e.state.copy()
    assert math.isnan(e.update(float("nan"), 0.0))
    np.testing.assert_array_equal(e.state, state)


@pytest.mark.parametrize(("field", "value"), [("mass_gear", 0.0), ("bearing_stiffness_y", -1.0),
                                              ("bearing_damping_y", float("nan"))])
def test_a_bad_bearing_model_is_refused(field: str, value: float) -> None:
    params = {"mass_gear": 1.0, "mass_pinion": 1.0, "bearing_damping_y": 10.0,
              "bearing_stiffness_y": 1e8, "sensor_rate": RATE} | {field: value}
    with pytest.raises(ParameterError, match=field):
        MeshForceEstimator.of_rig(params)
