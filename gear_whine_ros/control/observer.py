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

In block transport the motor synthesises the ripple from the coefficients the
controller sent at the end of the previous block (transport.py), so r comes from those
(the weights at that block's end and its output gain) through the harmonic-command
path's table (no command slot), and the update adapts on every sample as the
controller does: `observe_block`.
"""

from __future__ import annotations

import math

import numpy as np

from gear_whine_ros.control.fxlms import (
    C_LIMIT,
    C_TEETH,
    S_ENABLED,
    S_FROZEN,
    S_RAMP,
    S_SPEED,
    FxlmsController,
    _interp,
    fxlms_update,
    output_gain,
)
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.jit import kernel_jit

# The observer predicts from the adapted weights alone: it runs without a weight map.
NO_MAP_F, NO_MAP_W = np.zeros(0), np.zeros((0, 0))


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
    y = fxlms_update(c, harmonics, tf, tre, tim, NO_MAP_F, NO_MAP_W, w, s, theta_g, speed_g, e)
    return y, e


@kernel_jit
def observe_block(c: np.ndarray, harmonics: np.ndarray, tf: np.ndarray, tre: np.ndarray,
                  tim: np.ndarray, w: np.ndarray, s: np.ndarray, applied: np.ndarray,
                  theta_g: float, speed_g: float, disturbance: float,
                  block_end: bool) -> tuple[float, float]:
    """One open-loop sample in block transport; (ripple the motor applies, e).

    applied = (w_c,1, w_s,1, ..., gain): the coefficients in force, replaced by the
    controller's at the end of a block (block_end), as the motor receives them.
    """
    n = w.shape[0]
    gain = applied[n]
    speed = s[S_SPEED] if s[S_SPEED] != 0.0 else speed_g
    f_mesh = c[C_TEETH] * speed / (2.0 * math.pi)
    phase = c[C_TEETH] * theta_g
    r = gain * ripple_response(harmonics, tf, tre, tim, applied[:n], phase, f_mesh)
    y = 0.0
    for i in range(harmonics.shape[0]):
        h = harmonics[i]
        y += applied[2 * i] * math.cos(h * phase) + applied[2 * i + 1] * math.sin(h * phase)
    e = disturbance + r
    fxlms_update(c, harmonics, tf, tre, tim, NO_MAP_F, NO_MAP_W, w, s, theta_g, speed_g, e)
    if block_end:
        for i in range(n):
            applied[i] = w[i]
        applied[n] = output_gain(s)
    limit = c[C_LIMIT]  # the motor clips the synthesised ripple (physics.motor)
    return min(max(gain * y, -limit), limit), e


class Observer:
    """An FxLMS controller run open loop, one recorded sample at a time."""

    def __init__(self, controller: FxlmsController) -> None:
        c = controller.config
        if c.path_gain_error != 1.0 or c.path_phase_error != 0.0:
            # The prediction runs through the controller's own table: an erred model
            # would be both the plant and the model here, and show no error at all.
            raise ParameterError("a what-if or observer predicts with the FxLMS's table: "
                                 "path_gain_error and path_phase_error must be 1 and 0")
        if controller.weight_map is not None:
            raise ParameterError("a what-if or observer predicts from the adapted weights "
                                 "alone: it runs without a weight map")
        self.controller = controller
        self.applied = np.zeros(len(controller.weights) + 1)  # block transport: in force

    def update(self, theta_g: float, speed_g: float, measured: float) -> tuple[float, float]:
        """(ripple y [N m], predicted error e) from a recorded sample, taken as d."""
        f = self.controller
        return observe(f.coefficients, f.harmonics, f.table_f, f.table_re, f.table_im,
                       f.weights, f.status, float(theta_g), float(speed_g), float(measured))

    def update_in_block(self, theta_g: float, speed_g: float, measured: float,
                        block_end: bool) -> tuple[float, float]:
        """update() in block transport: the ripple from the coefficients in force."""
        f = self.controller
        return observe_block(f.coefficients, f.harmonics, f.table_f, f.table_re, f.table_im,
                             f.weights, f.status, self.applied, float(theta_g),
                             float(speed_g), float(measured), block_end)
