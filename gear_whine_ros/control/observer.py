"""The FxLMS open loop against recorded data: its own plant model instead of a plant.

A recorded error d(n) does not react to the controller's ripple, so the ripple's
effect is added by the narrowband model the controller itself assumes (the secondary-
path table, control/fxlms.py): the ripple y = sum_h w_c,h cos(h phi) + w_s,h sin(h phi)
reaches the error signal as

    r(n) = sum_h  w_c,h x'_c,h(n) + w_s,h x'_s,h(n)

with S_h read at h f_mesh from the speed the controller reads its table at, and w the
weights before this sample's update: those of the ripple applied over the last period
(S holds the one-tick command delay). The controller then adapts on the predicted
error e(n) = d(n) + r(n) with its own compiled update: no copy of the algorithm.
Used by `gear-whine whatif` (whatif.py) and by fxlms_node's observer mode.
"""

from __future__ import annotations

import math

import numpy as np

from gear_whine_ros.control.fxlms import (
    C_TEETH,
    S_ENABLED,
    S_FROZEN,
    S_RAMP,
    S_SPEED,
    FxlmsController,
    _interp,
    fxlms_update,
)
from gear_whine_ros.jit import kernel_jit


@kernel_jit
def ripple_response(harmonics: np.ndarray, tf: np.ndarray, tre: np.ndarray, tim: np.ndarray,
                    w: np.ndarray, phase: float, f_mesh: float) -> float:
    """r = sum_h w_c,h x'_c,h + w_s,h x'_s,h: the table's response to the weights' ripple."""
    r = 0.0
    for i in range(harmonics.shape[0]):
        h = harmonics[i]
        sr, si = _interp(h * abs(f_mesh), tf, tre, tim)
        cs = math.cos(h * phase)
        sn = math.sin(h * phase)
        r += w[2 * i] * (sr * cs - si * sn) + w[2 * i + 1] * (sr * sn + si * cs)
    return r


@kernel_jit
def observe(c: np.ndarray, harmonics: np.ndarray, tf: np.ndarray, tre: np.ndarray,
            tim: np.ndarray, w: np.ndarray, s: np.ndarray, theta_g: float, speed_g: float,
            disturbance: float) -> tuple[float, float]:
    """One open-loop sample: the predicted error e = d + r, then the update on it; (y, e)."""
    # The last output was zero while disabled and fading after a freeze: so is its response.
    gain = 0.0 if s[S_ENABLED] < 0.5 else (s[S_RAMP] if s[S_FROZEN] > 0.5 else 1.0)
    speed = s[S_SPEED] if s[S_SPEED] != 0.0 else speed_g  # the speed the table is read at
    f_mesh = c[C_TEETH] * speed / (2.0 * math.pi)
    e = disturbance + gain * ripple_response(harmonics, tf, tre, tim, w, c[C_TEETH] * theta_g,
                                             f_mesh)
    y = fxlms_update(c, harmonics, tf, tre, tim, w, s, theta_g, speed_g, e)
    return y, e


class Observer:
    """An FxLMS controller run open loop, one recorded sample at a time."""

    def __init__(self, controller: FxlmsController) -> None:
        self.controller = controller

    def update(self, theta_g: float, speed_g: float, measured: float) -> tuple[float, float]:
        """(ripple y [N m], predicted error e) from a recorded sample, taken as d."""
        f = self.controller
        return observe(f.coefficients, f.harmonics, f.table_f, f.table_re, f.table_im,
                       f.weights, f.status, float(theta_g), float(speed_g), float(measured))
