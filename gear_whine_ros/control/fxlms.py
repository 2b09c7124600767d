"""Harmonic FxLMS torque-ripple controller (paper Section 3, eqs. 17-21; Kuo).

For each targeted harmonic h of the mesh order the reference is cos and sin of h times
the mesh phase phi = z_g theta_g, taken from the gear's encoder angle. The output is

    y = sum_h  w_c,h cos(h phi) + w_s,h sin(h phi)                       (eq. 18)

and the weights follow the steepest descent of e^2 every sample (eq. 20):

    w_c,h <- (1 - lambda dt) w_c,h - kappa_h dt e x'_c,h,   likewise w_s,h,

with the filtered reference x' from the secondary-path table instead of a
convolution: for a sinusoid the path only scales and shifts it, so with S_h = S(h f_mesh)

    x'_c = Re(S_h) cos(h phi) - Im(S_h) sin(h phi),
    x'_s = Re(S_h) sin(h phi) + Im(S_h) cos(h phi).

Step size. Averaged over a mesh period the complex error of order h decays per sample
by (1 - kappa_h dt |S_h|^2 / 2). The step is normalised per order,
kappa_h = kappa / |S_h|^2, so every order converges with the same time constant
tau = 2 / kappa [s] whatever the path's gain. Two limits, checked at start
(`step_size_bound`, a ParameterError names the bound):

* the averaging needs tau to span several mesh periods: kappa <= f_mesh / 2;
* away from the orders the adaptive notch still has a gain, about kappa |S(f)| / |S_h|
  over the distance to the order, which closes a loop with the speed controller where
  |S| is large below the orders (a velocity error: |S| at 50 Hz is 10x its value at the
  orders). The bound is scaled by sqrt(min_h |S_h| / max |S(f < f_mesh)|) when that
  ratio is below 1: for the velocity error 32 1/s, where the rig was measured stable at
  20 and in a limit cycle at 40; accelerations keep f_mesh / 2.

Weight map (control.weight_map). With one, the ripple is made of the adapted weights
plus the map's at the current speed (`map_frequency`: the filtered speed with its lag
put back), and the adaptation only trims what the map leaves; its step size rises from 0
over `map_settle` after switch-on. Without one, w is all of it.

Safety. The output is limited to +-output_limit. If the unlimited output exceeds
divergence_factor times the limit, the output sits at the limit for more than a fifth
of the time (a running average over 50 ms), or a weight is not finite, the weights
freeze and the ripple ramps to zero over ramp_time; the state says so (`diverged`).
A NaN or inf in the error, angle or speed sample holds the weights and the last output
(no NaN reaches the output); after bad_samples consecutive bad samples (a dead sensor)
the held output fades to zero like a freeze. Bad samples are counted (the runner and
the node warn once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.contract.error_signals import NAMES
from gear_whine_ros.control.secondary_path import SecondaryPath
from gear_whine_ros.control.weight_map import WeightMap
from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.core.jit import kernel_jit
from gear_whine_ros.physics.motor import MAX_ORDER, HarmonicRipple

# The error signals (their contract: error_signals.py).
ERROR_SIGNALS = NAMES

# Coefficient vector of the compiled update (C_ADAPT 0: fixed weights, e.g. a sine dwell).
C_TEETH, C_KAPPA, C_LEAK, C_LIMIT, C_DT, C_DIVERGE, C_RAMP, C_HIGHPASS, C_ADAPT, C_SPEED_LP = (
    range(10)
)
C_SETTLE = 10  # [s] with a weight map: the step size's soft start after switch-on
N_COEF = 11
# Status vector.
S_ENABLED, S_FROZEN, S_RAMP, S_LAST, S_NAN, S_MEAN, S_MEAN_SET, S_DIVERGED, S_SPEED = range(9)
S_SATURATION, S_BAD_RUN, S_HOLD_RAMP, S_ACCEL, S_ON_FOR = 9, 10, 11, 12, 13
N_STATUS = 14
MAX_MEAN_SAMPLES = 100_000  # bounds the mesh-period mean's history at a near stand-still
GEAR_JOINT = 1  # the reference's angle: the gear's encoder (JOINT_NAMES index)
SATURATION_WINDOW = 0.05  # [s] running average of "at the limit"
SATURATION_SHARE = 0.2  # above this share of the time at the limit: diverged
BAD_SAMPLES = 50  # consecutive bad samples (one mesh period at 10 kHz) before fading


@dataclass(frozen=True)
class FxlmsConfig:
    """Options of the controller (SI)."""

    error_signal: str = "gear_bearing_loa"
    harmonics: tuple[int, ...] = (1, 2, 3)
    step_size: float = 20.0  # kappa [1/s]: per-order time constant 2 / kappa
    leakage: float = 0.0  # lambda [1/s]
    output_limit: float = 20.0  # [N m], keeps M_d = T_s + y positive at the paper's load
    divergence_factor: float = 2.0  # unlimited |y| beyond this times the limit: freeze
    ramp_time: float = 0.05  # [s] fade of the ripple after a freeze
    highpass_hz: float = 5.0  # DC removal of a velocity error signal [Hz]
    speed_filter_hz: float = 5.0  # low-pass of the speed that picks S(h f_mesh) [Hz]
    # With a weight map: the step size rises from 0 to step_size over this time after
    # switch-on [s] (a raised cosine; never above it, so within step_size_bound). The
    # update integrates e x', in which the error's other mesh orders (y_g'' has 2.7 m/s^2
    # at order 16) beat with the reference: an integrator started at once keeps an offset
    # of those beats' size, which then decays only with the time constant 2 / kappa
    # (measured at mesh 200 Hz: order 1 from 35 dB with the map alone to 15 dB within
    # 5 ms of the adaptation starting). The soft start divides the offset by about the
    # beats' cycles in it; it also lets the map's ripple reach the error first.
    map_settle: float = 0.02
    # The controller's model of S against the table: |S| times path_gain_error, its phase
    # plus path_phase_error [deg]. 1 and 0: the table as identified. A study of the
    # robustness to a wrong identification; the FxLMS's stability needs the phase error
    # within 90 deg at every order (Morgan 1980; Elliott, Signal Processing for Active
    # Control, 2001, ch. 3).
    path_gain_error: float = 1.0
    path_phase_error: float = 0.0

    def __post_init__(self) -> None:
        if self.error_signal not in ERROR_SIGNALS:
            raise ParameterError(
                f"fxlms parameter 'error_signal' = {self.error_signal!r} is not one of "
                f"{', '.join(ERROR_SIGNALS)}"
            )
        if not self.harmonics or any(
            not isinstance(h, int) or isinstance(h, bool) or not 1 <= h <= MAX_ORDER
            for h in self.harmonics
        ) or len(set(self.harmonics)) != len(self.harmonics):
            raise ParameterError(
                f"fxlms parameter 'harmonics' = {self.harmonics!r} must be distinct integers "
                f"in [1, {MAX_ORDER}]"
            )
        for name, low in (("step_size", 0.0), ("output_limit", 0.0), ("ramp_time", 0.0),
                          ("highpass_hz", 0.0), ("speed_filter_hz", 0.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > low):
                raise ParameterError(f"fxlms parameter '{name}' = {value!r} must be finite > 0")
        if not (math.isfinite(self.map_settle) and 0.0 <= self.map_settle <= 1.0):
            raise ParameterError(f"fxlms parameter 'map_settle' = {self.map_settle!r} must "
                                 "be in [0, 1] s")
        if not (math.isfinite(self.leakage) and self.leakage >= 0.0):
            raise ParameterError(f"fxlms parameter 'leakage' = {self.leakage!r} must be >= 0")
        if not (math.isfinite(self.path_gain_error) and 0.01 <= self.path_gain_error <= 100.0):
            raise ParameterError(f"fxlms parameter 'path_gain_error' = "
                                 f"{self.path_gain_error!r} must be in [0.01, 100]")
        if not (math.isfinite(self.path_phase_error)
                and -180.0 <= self.path_phase_error <= 180.0):
            raise ParameterError(f"fxlms parameter 'path_phase_error' = "
                                 f"{self.path_phase_error!r} must be in [-180, 180] deg")
        if not (math.isfinite(self.divergence_factor) and self.divergence_factor >= 1.0):
            raise ParameterError(
                f"fxlms parameter 'divergence_factor' = {self.divergence_factor!r} must be >= 1"
            )


def step_size_bound(mesh_frequency: float, path: SecondaryPath | None = None,
                    harmonics: tuple[int, ...] = (1, 2, 3)) -> float:
    """Largest step size kappa [1/s] (see the module docstring for both limits)."""
    bound = mesh_frequency / 2.0
    if path is None:
        return bound
    at_orders = min(abs(path(h * mesh_frequency)) for h in harmonics)
    below = path.frequency < mesh_frequency
    if not np.any(below):
        return bound
    ratio = at_orders / float(np.max(np.abs(path.gain[below])))
    return bound * math.sqrt(min(ratio, 1.0))


@kernel_jit
def _bracket(x: np.ndarray, f: float) -> tuple[int, float]:
    """For x[0] < f < x[-1] (increasing x): the index below f and the fraction to the next."""
    lo, hi = 0, x.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if x[mid] <= f:
            lo = mid
        else:
            hi = mid
    return lo, (f - x[lo]) / (x[hi] - x[lo])


@kernel_jit
def _interp(f: float, tf: np.ndarray, tre: np.ndarray, tim: np.ndarray) -> tuple[float, float]:
    """Linear interpolation of the table at f (held at the ends)."""
    n = tf.shape[0]
    if f <= tf[0]:
        return tre[0], tim[0]
    if f >= tf[n - 1]:
        return tre[n - 1], tim[n - 1]
    lo, u = _bracket(tf, f)
    return tre[lo] + u * (tre[lo + 1] - tre[lo]), tim[lo] + u * (tim[lo + 1] - tim[lo])


@kernel_jit
def _map_place(mf: np.ndarray, f: float) -> tuple[int, float]:
    """Where f [Hz] falls in the map's rows: the row below and the fraction to the next
    (held at the ends)."""
    n = mf.shape[0]
    if f <= mf[0]:
        return 0, 0.0
    if f >= mf[n - 1]:
        return n - 2, 1.0
    return _bracket(mf, f)


@kernel_jit
def _map_weight(mw: np.ndarray, lo: int, u: float, i: int) -> float:
    """Weight i of the map between row lo and the next, at the fraction u."""
    return mw[lo, i] + u * (mw[lo + 1, i] - mw[lo, i])


@kernel_jit
def lead_speed(c: np.ndarray, s: np.ndarray) -> float:
    """The filtered speed [rad/s] with the filter's lag put back (map_frequency)."""
    a = c[C_SPEED_LP]
    return s[S_SPEED] + c[C_DT] * (1.0 - a) / a * s[S_ACCEL]


@kernel_jit
def map_frequency(c: np.ndarray, s: np.ndarray) -> float:
    """The mesh frequency [Hz] the weight map is read at: the filtered speed plus its lag.

    The low-pass that keeps the mesh orders' speed wobble out of the table's frequency
    lags a run-up by its time constant, (1 - a) T / a for the filter's a: at 100 Hz/s of
    mesh that is 3 Hz, where a map entry's phase can turn by a radian. The filtered speed's
    own rate (low-passed once more) times that lag puts it back."""
    return abs(c[C_TEETH] * lead_speed(c, s) / (2.0 * math.pi))


@kernel_jit
def applied_weights(c: np.ndarray, mf: np.ndarray, mw: np.ndarray, w: np.ndarray,
                    s: np.ndarray, out: np.ndarray) -> None:
    """out = the weights the ripple is made of: the adapted w plus the weight map's at
    map_frequency (w alone without a map: mf with fewer than 2 rows)."""
    for i in range(w.shape[0]):
        out[i] = w[i]
    if mf.shape[0] < 2 or s[S_ENABLED] < 0.5:  # off, the ripple is zero: no map in it
        return
    lo, u = _map_place(mf, map_frequency(c, s))
    for i in range(w.shape[0]):
        out[i] += _map_weight(mw, lo, u, i)


@kernel_jit
def fxlms_update(c: np.ndarray, harmonics: np.ndarray, tf: np.ndarray, tre: np.ndarray,
                 tim: np.ndarray, mf: np.ndarray, mw: np.ndarray, w: np.ndarray,
                 s: np.ndarray, theta_g: float, speed_g: float, error: float) -> float:
    """One sample: adapt the weights w (2 per harmonic) with the error, return the ripple;
    mf, mw: the weight map's mesh frequencies [Hz] and weights (feed-forward added to w;
    fewer than 2 rows: none)."""
    dt = c[C_DT]
    if not (math.isfinite(theta_g) and math.isfinite(speed_g) and math.isfinite(error)):
        s[S_NAN] += 1.0
        s[S_BAD_RUN] += 1.0
        if s[S_BAD_RUN] >= BAD_SAMPLES:  # a dead sensor: fade the held output out
            s[S_HOLD_RAMP] = max(s[S_HOLD_RAMP] - dt / c[C_RAMP], 0.0)
        return s[S_LAST] * s[S_HOLD_RAMP]  # hold: weights unchanged, no NaN out
    s[S_BAD_RUN] = 0.0
    s[S_HOLD_RAMP] = 1.0
    if s[S_ENABLED] < 0.5:
        s[S_LAST] = 0.0
        s[S_ON_FOR] = 0.0  # the soft start begins again at the next switch-on
        return 0.0
    e = error
    if c[C_HIGHPASS] > 0.0:  # first-order DC removal (a velocity carries the speed)
        if s[S_MEAN_SET] < 0.5:
            s[S_MEAN] = e
            s[S_MEAN_SET] = 1.0
        s[S_MEAN] += c[C_HIGHPASS] * (e - s[S_MEAN])
        e -= s[S_MEAN]
    phase = c[C_TEETH] * theta_g
    # The table is read at a low-passed speed: the sampled speed carries the torsional
    # vibration at the mesh orders, and S picked at a frequency that wobbles with it
    # would bias the averaged gradient (measured: a floor at ~20 dB on order 1).
    if s[S_SPEED] == 0.0:
        s[S_SPEED] = speed_g
    step = c[C_SPEED_LP] * (speed_g - s[S_SPEED])
    s[S_SPEED] += step
    s[S_ACCEL] += c[C_SPEED_LP] * (step / dt - s[S_ACCEL])  # its rate, low-passed again
    f_mesh = c[C_TEETH] * s[S_SPEED] / (2.0 * math.pi)
    frozen = s[S_FROZEN] > 0.5
    adapt = c[C_ADAPT] > 0.5 and not frozen
    if adapt:  # the time adapted since switch-on (a drive may hold the adaptation first)
        s[S_ON_FOR] += dt
    soft = 1.0  # the step size's share: a raised cosine over C_SETTLE
    if s[S_ON_FOR] < c[C_SETTLE]:
        soft = 0.5 - 0.5 * math.cos(math.pi * s[S_ON_FOR] / c[C_SETTLE])
    decay = 1.0 - c[C_LEAK] * dt
    mapped = mf.shape[0] >= 2
    lo, u = _map_place(mf, map_frequency(c, s)) if mapped else (0, 0.0)
    y = 0.0
    for i in range(harmonics.shape[0]):
        h = harmonics[i]
        cs = math.cos(h * phase)
        sn = math.sin(h * phase)
        if adapt:
            sr, si = _interp(h * abs(f_mesh), tf, tre, tim)
            k = soft * c[C_KAPPA] / max(sr * sr + si * si, 1e-300) * dt
            w[2 * i] = decay * w[2 * i] - k * e * (sr * cs - si * sn)
            w[2 * i + 1] = decay * w[2 * i + 1] - k * e * (sr * sn + si * cs)
        wc, ws = w[2 * i], w[2 * i + 1]
        if mapped:  # the map's weights at this speed, the adapted ones trimming them
            wc += _map_weight(mw, lo, u, 2 * i)
            ws += _map_weight(mw, lo, u, 2 * i + 1)
        y += wc * cs + ws * sn
    limit = c[C_LIMIT]
    at_limit = 1.0 if abs(y) >= limit else 0.0
    s[S_SATURATION] += dt / SATURATION_WINDOW * (at_limit - s[S_SATURATION])
    if adapt and (not math.isfinite(y) or abs(y) > c[C_DIVERGE] * limit
                  or s[S_SATURATION] > SATURATION_SHARE):
        s[S_FROZEN] = 1.0
        s[S_DIVERGED] = 1.0
        s[S_RAMP] = 1.0
        frozen = True
        if not math.isfinite(y):
            for i in range(w.shape[0]):
                w[i] = 0.0
            y = 0.0
    if frozen:  # fade the frozen ripple out
        s[S_RAMP] = max(s[S_RAMP] - dt / c[C_RAMP], 0.0)
        y *= s[S_RAMP]
    y = min(max(y, -limit), limit)
    s[S_LAST] = y
    return y


def weight_fields(harmonics: tuple[int, ...] | np.ndarray) -> tuple[str, ...]:
    """Labels of the weights of these harmonics (/fxlms/weights): w_cos_1, w_sin_1, ..."""
    return tuple(f"w_{kind}_{int(h)}" for h in harmonics for kind in ("cos", "sin"))


@kernel_jit
def fxlms_block(c: np.ndarray, harmonics: np.ndarray, tf: np.ndarray, tre: np.ndarray,
                tim: np.ndarray, mf: np.ndarray, mw: np.ndarray, w: np.ndarray,
                s: np.ndarray, theta_g: np.ndarray, speed_g: np.ndarray, error: np.ndarray,
                first_tick: int, enable_at: int, trace: np.ndarray) -> None:
    """fxlms_update for every sample of a block; first_tick: the index of its first sample
    (from 1, as its stamp k T), the controller switching on at tick enable_at; trace[k]:
    the weights applied after sample k (the map's included)."""
    for k in range(theta_g.shape[0]):
        if first_tick + k >= enable_at:
            s[S_ENABLED] = 1.0
        fxlms_update(c, harmonics, tf, tre, tim, mf, mw, w, s, theta_g[k], speed_g[k],
                     error[k])
        applied_weights(c, mf, mw, w, s, trace[k])


@kernel_jit
def output_gain(s: np.ndarray) -> float:
    """The scale of the weights' ripple that fxlms_update would output now: 0 while off,
    the freeze's ramp after a divergence, the hold's fade after a run of bad samples."""
    if s[S_ENABLED] < 0.5:
        return 0.0
    gain = s[S_HOLD_RAMP]
    if s[S_FROZEN] > 0.5:
        gain *= s[S_RAMP]
    return gain


class FxlmsController:
    """The FxLMS controller for one error signal; call :meth:`update` once per sample."""

    def __init__(self, config: FxlmsConfig, path: SecondaryPath, period: float,
                 teeth_gear: int, mesh_frequency: float,
                 mesh_range: tuple[float, float] | None = None,
                 weight_map: WeightMap | None = None) -> None:
        """mesh_range: the lowest and highest mesh frequency [Hz] a speed profile reaches
        (default: mesh_frequency only); the table must cover the orders over all of it
        and the step size must suit its lowest speed. weight_map: the weights learned
        per speed (control.weight_map), added to the adapted ones; it must be of this
        error signal and these orders and cover the speed range."""
        if not (math.isfinite(period) and period > 0):
            raise ParameterError(f"fxlms period {period!r} must be > 0 s")
        lo, hi = mesh_range or (mesh_frequency, mesh_frequency)
        harmonics = np.array(config.harmonics, dtype=float)
        orders = np.unique(np.concatenate([harmonics * lo, harmonics * hi]))
        try:
            path.require(orders, config.error_signal)
        except InputFileError as exc:
            if mesh_range is None or lo == hi:
                raise
            raise InputFileError(f"{exc} (the speed profile reaches mesh {lo:g}-{hi:g} Hz)"
                                 ) from None
        if np.min(np.abs(path(orders))) <= 0.0:
            raise ParameterError(f"{path.source or 'secondary path'}: zero gain at a targeted "
                                 "order, the controller cannot act there")
        bound = min(step_size_bound(f, path, config.harmonics) for f in {lo, hi})
        if config.step_size > bound:
            at = f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}"
            raise ParameterError(
                f"fxlms parameter 'step_size' = {config.step_size:g} 1/s is outside the allowed "
                f"range (0, {bound:.3g}] 1/s for {config.error_signal} at {at} Hz "
                "(see control/fxlms.py: averaging and out-of-band loop gain)"
            )
        self.step_bound = bound  # [1/s] step_size_bound over the speed range
        self.config = config
        self.path = path
        highpass = 0.0
        if config.error_signal == "gear_angular_velocity":
            highpass = 1.0 - math.exp(-2.0 * math.pi * config.highpass_hz * period)
        self.coefficients = np.array([
            float(teeth_gear), config.step_size, config.leakage, config.output_limit, period,
            config.divergence_factor, config.ramp_time, highpass, 1.0,
            1.0 - math.exp(-2.0 * math.pi * config.speed_filter_hz * period),
            config.map_settle if weight_map is not None else 0.0,
        ])
        self.harmonics = np.array(config.harmonics, dtype=np.int64)
        self.table_f = np.ascontiguousarray(path.frequency, dtype=float)
        model = path.gain * config.path_gain_error * np.exp(
            1j * math.radians(config.path_phase_error))  # as identified unless erred
        self.table_re = np.ascontiguousarray(model.real, dtype=float)
        self.table_im = np.ascontiguousarray(model.imag, dtype=float)
        self.weights = np.zeros(2 * len(config.harmonics))
        self.weight_map = weight_map
        if weight_map is not None:
            weight_map.require(config.error_signal, config.harmonics, (lo, hi))
            self.map_f = np.ascontiguousarray(weight_map.frequency, dtype=float)
            self.map_w = np.ascontiguousarray(weight_map.weights, dtype=float)
        else:
            self.map_f, self.map_w = np.zeros(0), np.zeros((0, len(self.weights)))
        self.status = np.zeros(N_STATUS)
        self.status[S_HOLD_RAMP] = 1.0
        self.period = period
        # The weights after each of the latest samples, newest last (update_block), for
        # the mesh-period mean that harmonic_ripple sends.
        self.recent = np.zeros((0, len(self.weights)))

    @property
    def enabled(self) -> bool:
        return bool(self.status[S_ENABLED] > 0.5)

    @enabled.setter
    def enabled(self, on: bool) -> None:
        self.status[S_ENABLED] = 1.0 if on else 0.0

    @property
    def adapting(self) -> bool:
        return bool(self.coefficients[C_ADAPT] > 0.5)

    @adapting.setter
    def adapting(self, on: bool) -> None:
        """Off: the weights stay as they are (a fixed harmonic output, e.g. a sine dwell)."""
        self.coefficients[C_ADAPT] = 1.0 if on else 0.0

    @property
    def diverged(self) -> bool:
        return bool(self.status[S_DIVERGED] > 0.5)

    @property
    def holding(self) -> bool:
        """A run of bad samples: the weights held, the output fading."""
        return bool(self.status[S_BAD_RUN] >= BAD_SAMPLES)

    @property
    def saturation(self) -> float:
        """The share of the time at the output limit (a running average)."""
        return float(self.status[S_SATURATION])

    @property
    def invalid_samples(self) -> int:
        return int(self.status[S_NAN])

    @property
    def output(self) -> float:
        return float(self.status[S_LAST])

    def phase_speed(self, sampled: float) -> float:
        """The gear's speed [rad/s] to extrapolate the reference's phase with between
        samples (a drive synthesising the ripple over a block): the low-passed speed with
        its lag put back (map_frequency's), not the sample, whose torsional wobble at the
        mesh orders would make each block's phase error a sawtooth at the block rate, and
        the ripple lines at the orders +- the block rate. `sampled` until it is known."""
        if self.status[S_SPEED] == 0.0:
            return float(sampled)
        return float(lead_speed(self.coefficients, self.status))

    def applied_weights(self) -> np.ndarray:
        """The weights the ripple is made of now: the adapted ones plus the map's."""
        out = np.empty(len(self.weights))
        applied_weights(self.coefficients, self.map_f, self.map_w, self.weights, self.status,
                        out)
        return out

    def weight_fields(self) -> tuple[str, ...]:
        """Labels of the weights, e.g. for /fxlms/weights: w_cos_1, w_sin_1, ..."""
        return weight_fields(self.config.harmonics)

    def update(self, theta_g: float, speed_g: float, error: float) -> float:
        """New torque ripple y [N m] from the encoder angle and speed and the error sample."""
        return fxlms_update(self.coefficients, self.harmonics, self.table_f, self.table_re,
                            self.table_im, self.map_f, self.map_w, self.weights, self.status,
                            float(theta_g), float(speed_g), float(error))

    def update_block(self, theta_g: np.ndarray, speed_g: np.ndarray, error: np.ndarray,
                     first_tick: int, enable_at: int) -> None:
        """update() for each sample of a block (ticks from first_tick, on at enable_at)."""
        trace = np.empty((len(theta_g), len(self.weights)))
        fxlms_block(self.coefficients, self.harmonics, self.table_f, self.table_re,
                    self.table_im, self.map_f, self.map_w, self.weights, self.status,
                    # Copies: a received block's columns are read-only views, another
                    # numba specialisation to compile at the first block.
                    *(np.array(x, dtype=np.float64) for x in (theta_g, speed_g, error)),
                    first_tick, enable_at, trace)
        keep = self._mesh_period_samples() + 1
        self.recent = np.concatenate([self.recent, trace])[-keep:]

    def _mesh_period_samples(self) -> int:
        """Samples in one mesh period at the filtered speed (1 before it is known)."""
        speed = abs(float(self.status[S_SPEED]))
        teeth = float(self.coefficients[C_TEETH])
        if not (math.isfinite(speed) and speed > 0):
            return 1
        return max(1, min(math.ceil(2 * math.pi / (speed * teeth * self.period)),
                          MAX_MEAN_SAMPLES))

    def mesh_period_mean(self) -> np.ndarray:
        """The weights averaged over the last mesh period of samples (a fractional last
        sample makes the length exact). The weights move at multiples of the mesh
        frequency: the error's other orders times the references. This mean nulls those
        motions, which a block's one set of coefficients would otherwise alias into
        tones at the orders +- the block rate. It delays the adaptation by half a mesh
        period, against a time constant of 2 / step_size."""
        speed = abs(float(self.status[S_SPEED]))
        teeth = float(self.coefficients[C_TEETH])
        if len(self.recent) < 2 or not (math.isfinite(speed) and speed > 0):
            return self.applied_weights()
        length = min(2 * math.pi / (speed * teeth * self.period), len(self.recent))
        whole = int(length)
        part = length - whole
        window = np.ones(whole + (1 if part > 0 else 0))
        if part > 0:
            window[0] = part  # the oldest sample, partly
        rows = self.recent[-len(window):]
        return window @ rows / window.sum()

    def harmonic_ripple(self, time: float) -> HarmonicRipple:
        """The weights as the motor's harmonic command, in force from `time` [s]: the
        ripple of update()'s output, phase z_g theta_g of the gear (JOINT_NAMES[1])."""
        return HarmonicRipple(time, self.harmonics.copy(), self.mesh_period_mean(), GEAR_JOINT,
                              float(self.coefficients[C_TEETH]), output_gain(self.status),
                              self.config.output_limit)
