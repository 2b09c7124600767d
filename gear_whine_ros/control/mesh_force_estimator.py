"""A virtual sensor of the dynamic mesh force F_N from the two bearing accelerometers.

The gear and the pinion sit on their bearings in the line of action, and the only force
the model puts on them there is the mesh force (physics.linear_model, rows y_g, y_p of
eqs. 1-9; the sliding friction acts along the other axis):

    m_g y_g'' + c_y y_g' + k_y y_g = -F_N,      m_p y_p'' + c_y y_p' + k_y y_p = +F_N.

So each bearing's acceleration, inverted through its own 1-DOF equation, is F_N, and
their mean halves the variance of two independent accelerometers' noise:

    F_N_hat = ( (m_p a_p + c_y v_p + k_y x_p) - (m_g a_g + c_y v_g + k_y x_g) ) / 2.

v and x come from the measured a by integration. Three first-order sections keep a bias
and the slow drift out of them: a high-pass of the acceleration and two leaky
(trapezoidal) integrators, each with its corner at CORNER_HZ, far below the first mesh
order: at 100 Hz the three shift the phase by 3.4 deg and the magnitude by 0.2 %, and
the estimate's response to a static force is zero (it estimates F_N's fluctuation).

Why this estimator and not a Kalman filter on the whole 8-DOF model: the mesh force
enters the two bearing rows alone, so two scalar inversions are the whole model the
estimate needs, with no mesh stiffness (time-varying), no friction and no torsional
states to know; a full-state observer would have to model all three to reach the same
force, and its errors there would show in the estimate. What this one needs are the
bearing masses, stiffness and damping (RigParameters' mass_gear, mass_pinion,
bearing_stiffness_y, bearing_damping_y), which a rig measures by a tap test.
"""

from __future__ import annotations

import math

import numpy as np

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.jit import kernel_jit

CORNER_HZ = 2.0  # [Hz] of the high-pass and the leaky integrators
# Coefficients.
E_MG, E_MP, E_C, E_K, E_DT, E_HP, E_LEAK = range(7)
N_ECOEF = 7
# State per bearing (gear at 0, pinion at 4): the last a, high-passed a, v and x.
N_ESTATE = 8


@kernel_jit
def _bearing(c: np.ndarray, s: np.ndarray, base: int, a: float, mass: float) -> float:
    """m a + c v + k x of one bearing from its new acceleration sample (state s[base:])."""
    # First-order high-pass y[n] = hp (y[n-1] + a[n] - a[n-1]).
    hp = c[E_HP] * (s[base + 1] + a - s[base])
    s[base] = a
    # Leaky trapezoidal integrators, v from the high-passed a, x from v.
    v = c[E_LEAK] * s[base + 2] + 0.5 * c[E_DT] * (hp + s[base + 1])
    x = c[E_LEAK] * s[base + 3] + 0.5 * c[E_DT] * (v + s[base + 2])
    s[base + 1], s[base + 2], s[base + 3] = hp, v, x
    return mass * hp + c[E_C] * v + c[E_K] * x


@kernel_jit
def estimate_sample(c: np.ndarray, s: np.ndarray, a_gear: float, a_pinion: float) -> float:
    """F_N_hat [N] after one sample of both bearings' line-of-action accelerations; a
    non-finite sample gives NaN (the FxLMS holds on it) and leaves the state as it was."""
    if not (math.isfinite(a_gear) and math.isfinite(a_pinion)):
        return math.nan
    pinion = _bearing(c, s, 4, a_pinion, c[E_MP])
    gear = _bearing(c, s, 0, a_gear, c[E_MG])
    return 0.5 * (pinion - gear)


@kernel_jit
def estimate_series(c: np.ndarray, s: np.ndarray, a_gear: np.ndarray, a_pinion: np.ndarray,
                    out: np.ndarray) -> None:
    """estimate_sample for every sample, into out."""
    for k in range(a_gear.shape[0]):
        out[k] = estimate_sample(c, s, a_gear[k], a_pinion[k])


class MeshForceEstimator:
    """F_N_hat per sample from the bearings' line-of-action accelerations (a_g, a_p)."""

    def __init__(self, mass_gear: float, mass_pinion: float, damping: float,
                 stiffness: float, period: float, corner_hz: float = CORNER_HZ) -> None:
        for name, value in (("mass_gear", mass_gear), ("mass_pinion", mass_pinion),
                            ("bearing_stiffness_y", stiffness), ("period", period),
                            ("corner_hz", corner_hz)):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"mesh-force estimator: {name} = {value!r} must be > 0")
        if not (math.isfinite(damping) and damping >= 0):
            raise ParameterError(f"mesh-force estimator: bearing_damping_y = {damping!r} "
                                 "must be >= 0")
        if corner_hz >= 0.1 / period:
            raise ParameterError(f"mesh-force estimator: corner {corner_hz:g} Hz must be "
                                 f"well below the sample rate {1 / period:g} Hz")
        leak = math.exp(-2 * math.pi * corner_hz * period)
        self.coefficients = np.array([mass_gear, mass_pinion, damping, stiffness, period,
                                      leak, leak])
        self.state = np.zeros(N_ESTATE)

    @classmethod
    def of_rig(cls, params: object) -> MeshForceEstimator:
        """The estimator of a rig's parameters (physics.parameters.RigParameters or a
        mapping with the same names, e.g. a bag's /rig/config)."""
        get = params.get if isinstance(params, dict) else lambda k: getattr(params, k)
        return cls(float(get("mass_gear")), float(get("mass_pinion")),
                   float(get("bearing_damping_y")), float(get("bearing_stiffness_y")),
                   1.0 / float(get("sensor_rate")))

    def update(self, a_gear: float, a_pinion: float) -> float:
        return estimate_sample(self.coefficients, self.state, float(a_gear), float(a_pinion))

    def series(self, a_gear: np.ndarray, a_pinion: np.ndarray) -> np.ndarray:
        """The estimate over consecutive samples (continuing from the state)."""
        out = np.empty(len(a_gear))
        estimate_series(self.coefficients, self.state, np.ascontiguousarray(a_gear, float),
                        np.ascontiguousarray(a_pinion, float), out)
        return out
