"""Controller what-if: the FxLMS run open loop over a recorded bag (no plant, no ROS).

The recorded error d(n) is the disturbance the controller would see without its own
ripple. The plant is replaced by the narrowband secondary-path model the controller
itself assumes (control/observer.py): the predicted error is e = d + r, r the table's
response to the ripple, and the controller adapts on e with its own compiled update.

A recording with a ripple already (a controlled run) holds d + the recorded ripple's
response, which is estimated and subtracted first: the recorded ripple is demodulated
at every mesh order the table covers, over a sliding window of one mesh period centred
on the sample (its content at order m, whatever made it: the weights or their
jitter), and each order goes through S at its own frequency. Its content beyond those
orders (weight jitter driven by the broadband error) stays in d; its share is reported.

Not in the model, so not predicted (measured against closed-loop runs in the README):
the rig's reaction to the ripple beyond the error signal's narrowband response (the
torsional vibration the ripple adds to the encoder speed, which the table is read at;
the response at orders other than the ripple's own, including that of the weights'
jitter), the speed loop, clipping at the output limit (the time at the limit is
reported), and every signal but the error signal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.error_signals import CONTROLLERS, SIGNALS
from gear_whine_ros.contract.topics import (
    ENCODER,
    GEAR_BEARING_IMU,
    PINION_BEARING_IMU,
    TORQUE_RIPPLE,
)
from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import S_DIVERGED, S_ENABLED, FxlmsConfig, FxlmsController
from gear_whine_ros.control.observer import observe, observe_block
from gear_whine_ros.control.secondary_path import SecondaryPath
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.core.jit import kernel_jit
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies import analysis, recorded_settings

# Where each error signal is recorded: (topic, field (velocity: the gear's column), unit).
# The virtual one (D) is paired by its first input's topic and estimated from both
# bearings' (read_recording).
ERROR_FIELDS = {name: (s.topic.name if s.topic else GEAR_BEARING_IMU.name,
                       s.field or "linear_acceleration.y", s.unit)
                for name, s in SIGNALS.items()}
CONVERGED_DB = -20.0  # an order has converged once its residual stays below this
BLOCK_PERIODS = 2  # mesh periods per point of the residual envelope (10 ms at 200 Hz)
DEFAULT_CONTROL_START = 0.5  # [s] in a bag without a ripple, as `gear-whine simulate`
MIN_TICKS = 100


@kernel_jit
def _predict(c: np.ndarray, harmonics: np.ndarray, tf: np.ndarray, tre: np.ndarray,
             tim: np.ndarray, w: np.ndarray, s: np.ndarray, theta: np.ndarray,
             speed: np.ndarray, disturbance: np.ndarray, enable_at: int, error: np.ndarray,
             ripple: np.ndarray, weights: np.ndarray, ticks: np.ndarray, block: int,
             applied: np.ndarray) -> int:
    """The whole record, sample by sample; returns the first diverged sample (-1: none).

    block 0: samples transport; else blocks of that size, ending at the ticks (indices
    from 1) that are multiples of it; applied: observe_block's coefficients in force.
    """
    diverged_at = -1
    for n in range(theta.shape[0]):
        if n >= enable_at:
            s[S_ENABLED] = 1.0
        if block == 0:
            y, e = observe(c, harmonics, tf, tre, tim, w, s, theta[n], speed[n],
                           disturbance[n])
        else:
            y, e = observe_block(c, harmonics, tf, tre, tim, w, s, applied, theta[n],
                                 speed[n], disturbance[n], ticks[n] % block == 0)
        error[n] = e
        ripple[n] = y
        for i in range(w.shape[0]):
            weights[n, i] = w[i]
        if diverged_at < 0 and s[S_DIVERGED] > 0.5:
            diverged_at = n
    return diverged_at


@dataclass(frozen=True)
class Recording:
    """The ticks of a bag where encoder and error pair, with the recorded ripple."""

    time: np.ndarray  # [s] stamps
    theta_gear: np.ndarray  # [rad]
    gear_speed: np.ndarray  # [rad/s]
    error: np.ndarray  # the error signal as recorded
    ripple: np.ndarray  # [N m] recorded torque ripple (zeros without one)
    error_signal: str
    teeth_gear: int
    period: float  # [s] between ticks
    source: str
    fxlms: dict | None = None  # the recorded FxLMS's settings (contract.run_config)

    @property
    def control_start(self) -> float | None:
        """[s] the first non-zero recorded ripple, None in a baseline bag."""
        on = np.nonzero(self.ripple != 0.0)[0]
        return float(self.time[on[0]]) if len(on) else None


def read_recording(bag: str | Path, error_signal: str | None = None,
                   teeth_gear: int | None = None) -> Recording:
    """The what-if's inputs from a rig bag; an InputFileError says what is missing.
    error_signal: None for the recorded FxLMS's, else B's (the bag has no FxLMS).
    teeth_gear: the run's z_g where the bag does not record it, or to override it (said)."""
    if error_signal is not None and error_signal not in ERROR_FIELDS:
        raise InputFileError(f"error signal {error_signal!r} is not one of "
                             f"{', '.join(ERROR_FIELDS)}")
    data = read_rig_bag(bag)
    fxlms = recorded_settings.fxlms_of(data, bag)
    if error_signal is None:
        error_signal = fxlms["error_signal"] if fxlms else CONTROLLERS["B"]
        if error_signal not in ERROR_FIELDS:
            raise InputFileError(f"bag {bag}: the recorded error signal {error_signal!r} is "
                                 f"not one of {', '.join(ERROR_FIELDS)}")
        print(f"error signal {error_signal} ("
              + ("the bag's FxLMS's)" if fxlms else "B's: the bag records no FxLMS)"), flush=True)
    topic, field, _ = ERROR_FIELDS[error_signal]
    for need in dict.fromkeys((ENCODER.name, topic)):
        if need not in data or len(data[need]["time_ns"]) == 0:
            raise InputFileError(f"bag {bag}: missing topic {need} (needed for {error_signal})")
    enc, src = data[ENCODER.name], data[topic]
    if "gear" not in enc.get("name", ()):
        raise InputFileError(f"bag {bag}: {ENCODER.name} has no joint 'gear'")
    gear = enc["name"].index("gear")
    for column in ("position", "velocity"):
        if enc[column].ndim != 2 or enc[column].shape[1] <= gear:
            raise InputFileError(f"bag {bag}: {ENCODER.name} has no {column} of joint 'gear'")
    # Paired by header stamp, as fxlms_node pairs them.
    stamps, ie, ix = np.intersect1d(enc["stamp_ns"], src["stamp_ns"], return_indices=True)
    if len(stamps) < MIN_TICKS:
        raise InputFileError(f"bag {bag}: only {len(stamps)} ticks with both {ENCODER.name} "
                             f"and {topic}, too short")
    step = np.diff(stamps)
    uneven = np.abs(step - np.median(step)) > 0.01 * np.median(step)
    if np.any(uneven):
        raise InputFileError(f"bag {bag}: {np.count_nonzero(uneven)} gap(s) between the paired "
                             "ticks; the FxLMS needs an evenly sampled series")
    values = src[field][ix, gear] if field == "velocity" else src[field][ix]
    if SIGNALS[error_signal].virtual:
        values = _mesh_force_estimate(data, bag, stamps, values)
    rec = Recording(stamps / 1e9, enc["position"][ie, gear], enc["velocity"][ie, gear],
                    np.asarray(values, dtype=float),
                    _ripple_on_ticks(data.get(TORQUE_RIPPLE.name), stamps, bag),
                    error_signal, recorded_settings.teeth_gear(data, bag, teeth_gear),
                    float(np.median(step)) / 1e9, str(bag), fxlms)
    # The controller would hold its output over a bad sample; the prediction cannot.
    for name in ("theta_gear", "gear_speed", "error", "ripple"):
        bad = np.count_nonzero(~np.isfinite(getattr(rec, name)))
        if bad:
            raise InputFileError(f"bag {bag}: {bad} non-finite {name} sample(s)")
    return rec


def _mesh_force_estimate(data: dict, bag: str | Path, stamps: np.ndarray,
                         gear: np.ndarray) -> np.ndarray:
    """D's error over the paired ticks: the estimate from both bearings' LOA acceleration,
    with the bearing model the bag records (/rig/config; else the rig's defaults)."""
    pinion = data.get(PINION_BEARING_IMU.name)
    if pinion is None or len(pinion["time_ns"]) == 0:
        raise InputFileError(f"bag {bag}: missing topic {PINION_BEARING_IMU.name} (needed "
                             "for mesh_force_estimate)")
    at = np.searchsorted(pinion["stamp_ns"], stamps)
    if np.any(at >= len(pinion["stamp_ns"])) or np.any(pinion["stamp_ns"][
            np.minimum(at, len(pinion["stamp_ns"]) - 1)] != stamps):
        raise InputFileError(f"bag {bag}: {PINION_BEARING_IMU.name} misses some of the ticks")
    rate = 1e9 / float(np.median(np.diff(stamps)))
    estimator = ErrorSource("mesh_force_estimate",
                            recorded_settings.bearing_model(data, bag, rate)).estimator
    assert estimator is not None
    return estimator.series(np.asarray(gear, float),
                            np.asarray(pinion["linear_acceleration.y"][at], float))


def _ripple_on_ticks(topic: dict | None, stamps: np.ndarray, bag: object) -> np.ndarray:
    """The recorded ripple on the paired ticks; none recorded is zero (no FxLMS node)."""
    if topic is None or len(topic["time_ns"]) == 0:
        return np.zeros(len(stamps))
    recorded = topic["stamp_ns"]
    at = np.minimum(np.searchsorted(recorded, stamps), len(recorded) - 1)
    missing = np.count_nonzero(recorded[at] != stamps)
    if missing:
        raise InputFileError(f"bag {bag}: {TORQUE_RIPPLE.name} misses {missing} of the ticks")
    return np.asarray(topic["wrench.torque.z"][at], dtype=float)


def sliding_phasors(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
                    orders: tuple[int, ...]) -> np.ndarray:
    """(N, M) complex amplitude of x at each order, over one mesh period centred on each
    sample (the period in samples from the median speed). Near the record's ends the
    window keeps its length and moves inward: a part of a period would alias the other
    orders onto the estimate."""
    phase = teeth_gear * theta_gear
    span = min(len(x), max(2, round(2 * math.pi / float(np.median(np.diff(phase))))))
    lo = np.clip(np.arange(len(x)) - span // 2, 0, len(x) - span)
    hi = lo + span
    out = np.empty((len(x), len(orders)), dtype=complex)
    for i, m in enumerate(orders):
        sums = np.concatenate([[0.0], np.cumsum(x * np.exp(-1j * m * phase))])
        out[:, i] = 2.0 * (sums[hi] - sums[lo]) / (hi - lo)
    return out


def recorded_response(rec: Recording, path: SecondaryPath, blocks: bool = False
                      ) -> tuple[np.ndarray, float]:
    """The recorded ripple's response in the error signal at the orders the table covers,
    and the ripple's rms share beyond them (left in d). blocks: the ripple was the
    motor's synthesised one (the harmonic-command path: no period's delay)."""
    if rec.control_start is None:
        return np.zeros(len(rec.time)), 0.0
    f_mesh = rec.teeth_gear * rec.gear_speed / (2 * math.pi)
    top = int(path.frequency[-1] // float(np.max(f_mesh)))
    orders = tuple(m for m in range(1, top + 1) if m * np.min(f_mesh) >= path.frequency[0])
    if not orders:
        raise InputFileError(f"{path.source or 'secondary path'}: covers no mesh order of the "
                             "recording, the recorded ripple's response cannot be subtracted")
    phase = rec.teeth_gear * rec.theta_gear
    content = sliding_phasors(rec.theta_gear, rec.ripple, rec.teeth_gear, orders)
    if not blocks:  # the ripple commanded at the previous sample reaches this one
        content = np.vstack([np.zeros((1, len(orders))), content[:-1]])
    response = np.zeros(len(phase))
    modelled = np.zeros(len(phase))
    for i, m in enumerate(orders):
        carrier = np.exp(1j * m * phase)
        response += np.real(path(m * f_mesh) * content[:, i] * carrier)
        modelled += np.real(content[:, i] * carrier)
    share = math.sqrt(np.mean((rec.ripple[1:] - modelled[1:]) ** 2) / np.mean(rec.ripple ** 2))
    return response, share


@dataclass(frozen=True)
class OrderResult:
    """The prediction at one controlled order."""

    order: int
    disturbance: float  # amplitude of d over the window [error unit]
    predicted: float  # amplitude of the predicted error e over the window
    recorded: float  # amplitude of the recorded error over the window
    convergence_time: float | None  # [s] after control start until the residual stays
    #                                 below CONVERGED_DB; None: not within the record
    weight: complex  # final w_c - j w_s [N m]: y_h = Re(weight exp(j h phi))

    @property
    def attenuation_db(self) -> float:
        return _db(self.disturbance, self.predicted)

    @property
    def recorded_attenuation_db(self) -> float:
        """The recorded controller's, against the same estimated d (0 in a baseline bag)."""
        return _db(self.disturbance, self.recorded)


def _db(before: float, after: float) -> float:
    """20 log10(before / after); nan when there is nothing at the order to begin with."""
    if before <= 0.0:
        return math.nan
    return math.inf if after <= 0.0 else 20 * math.log10(before / after)


@dataclass
class WhatIf:
    """The open-loop prediction over a recording."""

    recording: Recording
    config: FxlmsConfig
    control_start: float  # [s]
    window: tuple[float, float]  # [s]
    mesh_frequency: float  # [Hz] over the window
    disturbance: np.ndarray  # d per tick
    error: np.ndarray  # predicted e = d + r per tick
    ripple: np.ndarray  # [N m] the what-if controller's output per tick
    weights: np.ndarray  # (N, 2 H) after each tick
    orders: list[OrderResult]
    diverged_at: float | None  # [s] when the controller froze, None: it did not
    at_limit: float  # share of the time after control start with |y| at the output limit
    unmodelled_ripple: float  # rms share of the recorded ripple beyond the table's orders
    envelope: tuple[np.ndarray, np.ndarray]  # block times [s], residual per order [dB]


def what_if(rec: Recording, config: FxlmsConfig, path: SecondaryPath,
            control_start: float | None = None, start: float | None = None,
            end: float | None = None, transport: Transport | None = None) -> WhatIf:
    """Run the FxLMS open loop over the recording (see the module docstring).

    transport: the recording's and the what-if's (default blocks of 20): with blocks
    the controller's coefficients take effect from the end of each block on, and the
    recorded ripple is the motor's synthesised one.
    """
    transport = transport or Transport()
    if control_start is None:
        control_start = rec.control_start
    if control_start is None:
        control_start = min(DEFAULT_CONTROL_START, float(rec.time[len(rec.time) // 2]))
    if not (math.isfinite(control_start) and rec.time[0] <= control_start < rec.time[-1]):
        raise InputFileError(f"control start {control_start!r} s is outside the bag's "
                             f"[{rec.time[0]:g}, {rec.time[-1]:g}) s")
    enable_at = int(np.searchsorted(rec.time, control_start - 1e-9))
    marker = (np.arange(len(rec.time)) >= enable_at).astype(float)
    # The analysis window by analysis.steady_window's rules, the what-if switching on.
    frame = analysis.BagData(rec.time, rec.theta_gear, rec.gear_speed, {}, {}, marker,
                             marker, rec.teeth_gear, 1.0 / rec.period)
    t0, t1 = analysis.steady_window(frame, start, end)
    window = (rec.time >= t0) & (rec.time <= t1)
    span = rec.theta_gear[window]
    if len(span) < 2 or (span[-1] - span[0]) * rec.teeth_gear < 2 * math.pi:
        raise InputFileError(f"window [{t0:g}, {t1:g}] s holds less than one mesh period")
    f_mesh = rec.teeth_gear * rec.gear_speed / (2 * math.pi)
    mesh_frequency = float(np.mean(f_mesh[window]))
    controller = FxlmsController(config, path, rec.period, rec.teeth_gear, mesh_frequency)
    # The table is read at the speed of every sample: it must cover all of them.
    controlled = f_mesh[enable_at:]
    path.require(np.outer(config.harmonics, [controlled.min(), controlled.max()]).ravel(),
                 config.error_signal)
    response, unmodelled = recorded_response(rec, path, transport.blocks)
    disturbance = rec.error - response
    n = len(rec.time)
    error, ripple = np.zeros(n), np.zeros(n)
    weights = np.zeros((n, len(controller.weights)))
    f = controller
    diverged = _predict(f.coefficients, f.harmonics, f.table_f, f.table_re, f.table_im,
                        f.weights, f.status, rec.theta_gear, rec.gear_speed, disturbance,
                        enable_at, error, ripple, weights,
                        np.round(rec.time / rec.period).astype(np.int64),
                        transport.block_size if transport.blocks else 0,
                        np.zeros(len(f.weights) + 1))
    orders = config.harmonics
    theta = rec.theta_gear[window]
    amp = {name: analysis.order_amplitudes(theta, x[window], rec.teeth_gear, orders)
           for name, x in (("d", disturbance), ("e", error), ("rec", rec.error))}
    times, residual = residual_envelope(rec.time[enable_at:], rec.theta_gear[enable_at:],
                                        rec.teeth_gear, disturbance[enable_at:],
                                        error[enable_at:], orders)
    results = [
        OrderResult(h, float(amp["d"][i]), float(amp["e"][i]), float(amp["rec"][i]),
                    settled(times, residual[:, i], control_start),
                    complex(f.weights[2 * i], -f.weights[2 * i + 1]))
        for i, h in enumerate(orders)
    ]
    at_limit = float(np.mean(np.abs(ripple[enable_at:]) >= config.output_limit * (1 - 1e-12)))
    return WhatIf(rec, config, control_start, (t0, t1), mesh_frequency, disturbance, error,
                  ripple, weights, results,
                  float(rec.time[diverged]) if diverged >= 0 else None, at_limit, unmodelled,
                  (times, residual))


def residual_envelope(time: np.ndarray, theta_gear: np.ndarray, teeth_gear: int,
                      d: np.ndarray, e: np.ndarray, orders: tuple[int, ...]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Residual 20 log10(|E_h| / |D_h|) [dB] per block of BLOCK_PERIODS mesh periods.

    Block times are the blocks' mean sample times [s]; the last, partial block is
    dropped. The mean is removed per block (a velocity error carries the speed).
    """
    # Unweighted: over 2 periods a Hann window leaves about one, and the convergence
    # time is read to a block (measured: order 1 then 25 ms later than 2 / kappa ln 10).
    whole, block, count, (d_h, e_h) = analysis.block_phasors(theta_gear, teeth_gear, (d, e),
                                                             orders, BLOCK_PERIODS, hann=False)
    times = np.bincount(block, time[whole]) / count
    with np.errstate(divide="ignore", invalid="ignore"):  # nothing at the order: nan
        out = 20 * np.log10(np.abs(e_h) / np.abs(d_h))
    return times, out


def settled(times: np.ndarray, residual_db: np.ndarray, control_start: float) -> float | None:
    """Convergence time [s]: from control start to the first block of the final run of
    blocks below CONVERGED_DB; None if the last block is above it."""
    above = np.nonzero(~(residual_db < CONVERGED_DB))[0]
    if len(times) == 0 or (len(above) and above[-1] == len(times) - 1):
        return None
    if not len(above):
        return float(times[0] - control_start)
    return float(times[above[-1] + 1] - control_start)
