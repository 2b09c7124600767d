"""Analysis of a rig bag: order amplitudes, PSDs, TE, contact forces, friction loss.

Order amplitudes are by order tracking with the encoder: each signal is demodulated by
the encoder's mesh phase, h z_g theta_g, over a whole number of mesh periods, which is
what the FxLMS itself cancels. Residuals below about -30 dB depend on the method
(fixed-frequency FFT bins, or resampling to uniform angle, give other numbers there;
docs/model.md, Numerics): this one is stated in every table.

The steady window is chosen automatically unless given: the last 0.5 s of the bag
(or its second half if shorter), starting no earlier than 1 s after the controller
switched on (the first non-zero torque ripple) and 0.5 s after the start.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.topics import TOPICS_BY_NAME
from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.studies import recorded_settings

# The signals of the paper's Figs. 7-10, by topic and field: (label, topic, field, unit).
SIGNALS = (
    ("theta_g_ddot", "/rig/gear/angular_acceleration", "accel.angular.z", "rad/s^2"),
    ("theta_p_ddot", "/rig/pinion/angular_acceleration", "accel.angular.z", "rad/s^2"),
    ("y_g_ddot", "/rig/gear_bearing/imu", "linear_acceleration.y", "m/s^2"),
    ("y_p_ddot", "/rig/pinion_bearing/imu", "linear_acceleration.y", "m/s^2"),
    ("x_g_ddot", "/rig/gear_bearing/imu", "linear_acceleration.x", "m/s^2"),
    ("x_p_ddot", "/rig/pinion_bearing/imu", "linear_acceleration.x", "m/s^2"),
)
# Signals computed from the recorded ones: the mesh-force estimate of controller D
# (control.mesh_force_estimator) from y_g'' and y_p'', with the bag's bearing model.
ESTIMATED = (("F_N_hat", "N"),)
UNITS = {label: unit for label, _, _, unit in SIGNALS} | dict(ESTIMATED)
ORDERS = (1, 2, 3)
# Levels in dB against the references vibration engineers quote (ISO 1683: 1 um/s^2).
DB_REFERENCES = {"m/s^2": (1e-6, "1 um/s^2"), "rad/s^2": (1.0, "1 rad/s^2"),
                 "N": (1.0, "1 N")}
CONTROL_SETTLE = 1.0  # [s] after the controller switches on
STARTUP = 0.5  # [s] the PID's start-up
WINDOW = 0.5  # [s]


@dataclass
class BagData:
    """The arrays of a rig bag the analysis needs, on the tick time base."""

    time: np.ndarray  # [s]
    theta_gear: np.ndarray  # [rad]
    gear_speed: np.ndarray  # [rad/s]
    signals: dict[str, np.ndarray]
    mesh: dict[str, np.ndarray]
    steady_torque: np.ndarray
    torque_ripple: np.ndarray
    teeth_gear: int
    rate: float
    fxlms: dict | None = None  # the FxLMS's recorded settings (contract.run_config)

    @property
    def control_start(self) -> float | None:
        on = np.nonzero(self.torque_ripple != 0.0)[0]
        return float(self.time[on[0]]) if len(on) else None


def load(path: str | Path, teeth_gear: int | None = None) -> BagData:
    """Read a rig bag (from the offline runner or the node graph); teeth_gear: the run's
    z_g where the bag does not record it, or to override it (said)."""
    data = read_rig_bag(path)
    need = {"/rig/encoder", "/rig/mesh", "/drive/steady_torque", "/drive/torque_ripple",
            *(topic for _, topic, _, _ in SIGNALS)}
    if not data:
        raise InputFileError(f"bag {path}: empty (no topics)")
    missing = sorted(need - set(data))
    if missing:
        raise InputFileError(f"bag {path}: missing topic(s) {', '.join(missing)}")
    for topic in sorted(need):
        expected = TOPICS_BY_NAME[topic].msgtype
        if data[topic]["msgtype"] != expected:
            raise InputFileError(f"bag {path}: {topic} is {data[topic]['msgtype']}, "
                                 f"not {expected}")
    _cut_at_common_end(data, need, path)
    encoder = data["/rig/encoder"]
    n = len(encoder["time_ns"])
    if n < 100:
        raise InputFileError(f"bag {path}: only {n} encoder messages, too short to analyse")
    time = encoder["time_ns"] / 1e9
    signals = {}
    for label, topic, field, _ in SIGNALS:
        values = data[topic].get(field, np.zeros(0))  # absent: the topic has no messages
        if len(values) != n:
            raise InputFileError(f"bag {path}: {topic} has {len(values)} messages, "
                                 f"the encoder {n}")
        signals[label] = values
    mesh = data["/rig/mesh"].get("columns")
    if not mesh:
        raise InputFileError(f"bag {path}: /rig/mesh has no labelled columns")
    step = np.diff(time)
    rate = 1.0 / float(np.median(step))
    gaps = np.flatnonzero(step > 1.5 / rate)
    if len(gaps):  # order tracking over a gap would mix unrelated samples
        raise InputFileError(f"bag {path}: the ticks have a gap of {step[gaps[0]]:.4g} s at "
                             f"{time[gaps[0]]:.4f} s (a damaged chunk left out by a repair?)")
    steady = data["/drive/steady_torque"].get("wrench.torque.z", np.zeros(0))
    # A graph without an FxLMS node records no ripple message: the ripple was zero.
    ripple = data["/drive/torque_ripple"].get("wrench.torque.z", np.zeros(n))
    for topic, values in (("/drive/steady_torque", steady), ("/drive/torque_ripple", ripple)):
        if len(values) != n:
            raise InputFileError(f"bag {path}: {topic} has {len(values)} messages, "
                                 f"the encoder {n}")
    signals["F_N_hat"] = ErrorSource(
        "mesh_force_estimate", recorded_settings.bearing_model(data, path, rate)
    ).estimator.series(signals["y_g_ddot"], signals["y_p_ddot"])
    return BagData(time, encoder["position"][:, 1], encoder["velocity"][:, 1], signals, mesh,
                   steady, ripple, recorded_settings.teeth_gear(data, path, teeth_gear), rate,
                   recorded_settings.fxlms_of(data, path))


def _cut_at_common_end(data: dict, topics: set[str], path: str | Path) -> None:
    """Cut the per-tick topics at the last tick all of them hold (a recording cut short).

    A recorder killed mid-run (then `bag repair`ed) holds each topic up to a slightly
    different tick, as it took them in turn; the ticks they all hold are analysable.
    """
    ends = [int(data[t]["time_ns"][-1]) for t in topics if len(data[t]["time_ns"])]
    if not ends or len({int(data[t]["time_ns"][-1]) for t in topics
                        if len(data[t]["time_ns"])}) == 1:
        return
    end = min(ends)
    for topic in topics:
        entry = data[topic]
        keep = int(np.searchsorted(entry["time_ns"], end, side="right"))
        total = len(entry["time_ns"])
        for key, value in entry.items():
            if isinstance(value, np.ndarray) and value.shape[:1] == (total,):
                entry[key] = value[:keep]
            elif key == "columns":
                entry[key] = {name: column[:keep] for name, column in value.items()}
    warnings.warn(f"bag {path}: its topics end at different ticks (a recording cut short?): "
                  f"analysed up to {end / 1e9:.4f} s, the last tick all of them hold",
                  stacklevel=3)


def steady_window(d: BagData, start: float | None = None,
                  end: float | None = None) -> tuple[float, float]:
    """The analysis window [s]: given, or chosen as the module docstring says."""
    t_end = float(d.time[-1]) if end is None else end
    if start is None:
        start = max(t_end - WINDOW, STARTUP)
        if d.control_start is not None:
            start = max(start, d.control_start + CONTROL_SETTLE)
        if t_end - start < 0.1:
            start = float(d.time[0]) + 0.5 * (t_end - float(d.time[0]))
    if not d.time[0] <= start < t_end <= d.time[-1] + 1e-9:
        raise InputFileError(
            f"window [{start:g}, {t_end:g}] s is outside the bag's "
            f"[{d.time[0]:g}, {d.time[-1]:g}] s"
        )
    return start, t_end


def order_amplitudes(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
                     orders: tuple[int, ...] = ORDERS) -> np.ndarray:
    """Amplitudes at the mesh orders by demodulation with the encoder's mesh phase.

    2 sum v_k x_k exp(-j h phi_k) / sum v_k over the samples of a whole number of mesh
    periods (by the encoder angle), v a Hann window: the uniform-time demodulation the
    FxLMS itself performs, weighted so that what lies between the orders does not leak
    in. Unweighted, the rectangular window's sidelobes (-13 dB, falling 6 dB per octave)
    let content 0.5 orders away in at about -44 dB over 100 periods: with blocks
    transport the lines at multiples of 100 Hz that the block rate makes with the mesh
    (there in the baseline too) then set a floor of 44-68 dB of attenuation where the
    Hann-weighted figure is 64-132 dB (the study's three controllers, measured). Hann's
    sidelobes are 51 dB down five bins away and fall by 18 dB per octave.
    Weighting by the angle increments instead (resampling to uniform angle) is not the
    same at deep attenuation: the encoder sits on the vibrating gear, and its torsional
    vibration at the orders would mix the strong higher orders into orders 1-3 (seen:
    -40 dB floors where this measure shows -60 dB and below).
    """
    periods = math.floor((theta_gear[-1] - theta_gear[0]) * teeth_gear / (2 * math.pi))
    if periods < 1:
        raise ValueError("the window holds less than one mesh period")
    # The sample nearest to the end of the last whole period ends the record (exclusive),
    # and the mean is removed: with F_N's 440 N of mean one sample too many would leak
    # 0.2 N onto every order.
    end = theta_gear[0] + periods * 2 * math.pi / teeth_gear
    stop = int(np.argmin(np.abs(theta_gear - end)))
    xs = x[:stop] - np.mean(x[:stop])
    weight = np.hanning(stop + 2)[1:-1]  # no zero at the ends: every sample counts
    phase = teeth_gear * theta_gear[:stop]
    return np.abs(np.array([2.0 * np.sum(weight * xs * np.exp(-1j * h * phase))
                            for h in orders]) / np.sum(weight))


def block_phasors(theta_gear: np.ndarray, teeth_gear: int, signals: Sequence[np.ndarray],
                  orders: tuple[int, ...], block_periods: int, hann: bool = True
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """Order phasors per block of `block_periods` whole mesh periods (by the encoder
    angle; the last, partial block dropped), Hann-weighted over each block's phase span,
    each block's weighted mean removed: 2 sum w_k (x_k - mean) exp(-j h phase_k) / sum w_k.

    The weighting is for leakage: a block ends on the sample nearest its last period's
    end, not on it (55.6 samples per period at mesh 180 Hz and 10 kHz), and unweighted the
    high mesh orders of an acceleration (order 16 of y_g'' at 2.7 m/s^2) leak into orders
    1-3 at -40 dB of themselves, above a weak order 1. Hann's sidelobes fall as the cube
    of the distance. `hann=False` weights every sample alike (a block's whole length
    counts, for timing to a block of 2 periods). Returns the samples kept (a mask), their
    block index, the samples per block and, per signal, its (blocks, orders) phasors."""
    phase = teeth_gear * theta_gear
    span = 2 * math.pi * block_periods
    block = ((phase - phase[0]) // span).astype(np.int64)
    whole = block < block[-1]
    block, phase = block[whole], phase[whole]
    count = np.bincount(block).astype(float)
    weight = (1.0 - np.cos(2 * math.pi * ((phase - phase[0]) % span) / span) if hann
              else np.ones(len(phase)))
    total_weight = np.bincount(block, weight)
    kept = [x[whole] for x in signals]
    means = [np.bincount(block, weight * x) / total_weight for x in kept]
    out = [np.empty((len(count), len(orders)), dtype=complex) for _ in signals]
    for i, h in enumerate(orders):
        carrier = weight * np.exp(-1j * h * phase)
        total = np.bincount(block, carrier.real) + 1j * np.bincount(block, carrier.imag)
        for x, mean, phasors in zip(kept, means, out, strict=True):
            sums = (np.bincount(block, x * carrier.real)
                    + 1j * np.bincount(block, x * carrier.imag))
            phasors[:, i] = 2.0 / total_weight * (sums - mean * total)
    return whole, block, count, out


@dataclass(frozen=True)
class OrderLevels:
    """Averaged order levels of a noisy signal (order_levels): amplitudes [unit]."""

    measured: np.ndarray  # RMS-averaged amplitude at each order, noise included
    floor: float  # the noise's RMS amplitude in an order bin, from the bins between
    segments: int

    def level(self, floor: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Each order's own amplitude sqrt(measured^2 - floor^2), and whether it is at
        the floor (not above it: then the floor is returned, a bound). floor: another
        record's (the uncontrolled run's), default this one's."""
        floor = self.floor if floor is None else floor
        own = np.sqrt(np.maximum(self.measured**2 - floor**2, 0.0))
        at_floor = own <= floor
        return np.where(at_floor, floor, own), at_floor


def order_levels(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
                 orders: tuple[int, ...] = ORDERS, segment_periods: int = 20) -> OrderLevels:
    """Order levels averaged over segments, and the noise floor of an order bin.

    The record is cut into consecutive segments of `segment_periods` whole mesh periods
    (by the encoder angle); in each, the phasors at the orders and at the bins between
    them (multiples of 1 / segment_periods of the mesh order, at least a quarter order
    from any whole order) by order_amplitudes' demodulation, Hann-weighted over the
    segment: the mesh's strong higher orders (K_m's steps reach order 40 and more) would
    leak into the bins between through the rectangular window's -13 dB sidelobes when a
    segment does not end exactly on a period; Hann's sidelobes are 51 dB down five bins
    away and fall by 18 dB per octave. Powers are averaged over the segments (an order
    analyser's RMS averaging). The floor is the median over the bins between of their
    mean power: white noise fills every bin alike, and the median ignores the few
    tones a controller may put between the orders. OrderLevels.level then takes the
    floor out: a residual cancelled into the noise reads "at the floor", the same for
    any draw of the noise, rather than a random small number.
    """
    steps = np.arange(1, round((max(orders) + 0.5) * segment_periods) + 1) / segment_periods
    between = steps[np.abs(steps - np.round(steps)) >= 0.25 - 1e-9]
    bins = np.concatenate([np.asarray(orders, dtype=float), between])
    power, count = _averaged_powers(theta_gear, x, teeth_gear, bins, segment_periods)
    return OrderLevels(np.sqrt(power[: len(orders)]),
                       math.sqrt(float(np.median(power[len(orders) :]))), count)


def order_spectrum(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
                   max_order: float = 4.0, segment_periods: int = 20
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The averaged order spectrum: orders k / segment_periods up to max_order and their
    RMS-averaged amplitudes [unit], as order_levels computes them."""
    bins = np.arange(1, round(max_order * segment_periods) + 1) / segment_periods
    power, _ = _averaged_powers(theta_gear, x, teeth_gear, bins, segment_periods)
    return bins, np.sqrt(power)


def _averaged_powers(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
                     bins: np.ndarray, segment_periods: int) -> tuple[np.ndarray, int]:
    """Mean |phasor|^2 at each order bin over Hann-weighted segments of whole periods."""
    if segment_periods < 8:  # a quarter order = 2 bins: the bins between clear of Hann's lobe
        raise ValueError("a segment needs at least 8 mesh periods (bins between orders)")
    per_segment = segment_periods * 2 * math.pi / teeth_gear
    count = math.floor((theta_gear[-1] - theta_gear[0]) / per_segment)
    if count < 1:
        raise ValueError(f"the record holds less than one segment of {segment_periods} "
                         "mesh periods")
    bounds = np.searchsorted(theta_gear, theta_gear[0] + np.arange(count + 1) * per_segment)
    power = np.zeros(len(bins))
    for lo, hi in itertools.pairwise(bounds):
        seg = x[lo:hi] - np.mean(x[lo:hi])
        weights = np.hanning(len(seg) + 2)[1:-1]  # zero just outside the segment
        seg = seg * weights / np.mean(weights)  # an order's amplitude stays its amplitude
        power += np.abs(_phasors_at(teeth_gear * theta_gear[lo:hi], seg, bins)) ** 2
    return power / count, count


def _phasors_at(phase: np.ndarray, x: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """(2 / N) sum x_k exp(-j h phase_k) for each (real) order h."""
    return 2.0 / len(x) * (np.exp(-1j * np.outer(orders, phase)) @ x)


def _phasors(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
             orders: tuple[int, ...]) -> np.ndarray:
    phase = teeth_gear * theta_gear
    return np.array([2.0 / len(x) * np.sum(x * np.exp(-1j * h * phase)) for h in orders])


def order_component(theta_gear: np.ndarray, x: np.ndarray, teeth_gear: int,
                    orders: tuple[int, ...] = ORDERS) -> np.ndarray:
    """The part of x at the given mesh orders, rebuilt on the samples (band-limited)."""
    phase = teeth_gear * theta_gear
    return sum(np.real(c * np.exp(1j * h * phase)) for h, c in
               zip(orders, _phasors(theta_gear, x, teeth_gear, orders), strict=True))


@dataclass
class Analysis:
    """Figures of one bag over its steady window."""

    window: tuple[float, float]
    orders: dict[str, np.ndarray]  # label -> amplitudes at ORDERS
    transmission_error_pp: float  # [m]
    normal_force_pp: float  # [N]
    normal_force_std: float  # [N]
    friction_loss_mean: float  # [W]
    normal_force_orders: np.ndarray  # [N] F_N at ORDERS
    transmission_error_orders: np.ndarray  # [m] delta at ORDERS
    ripple_km_correlation: float  # [-] of y(t) with K_m(t) at ORDERS; nan without ripple
    ripple_fn_correlation: float  # [-] of y(t) with F_N(t) at ORDERS; nan without ripple
    mesh_frequency: float  # [Hz]

    def table(self) -> str:
        lines = [f"window {self.window[0]:.3f}-{self.window[1]:.3f} s, mesh frequency "
                 f"{self.mesh_frequency:.3f} Hz (order tracking by the encoder angle)",
                 "signal          unit      order 1       order 2       order 3"]
        for label, amps in self.orders.items():
            lines.append(f"{label:15s} {UNITS[label]:8s} "
                         + " ".join(f"{a:13.5e}" for a in amps))
        lines += [
            f"TE peak-to-peak          {self.transmission_error_pp * 1e6:.5f} um",
            f"F_N fluctuation          {self.normal_force_pp:.3f} N p-p, "
            f"{self.normal_force_std:.3f} N rms",
            "F_N at orders 1-3        "
            + " ".join(f"{a:.4g}" for a in self.normal_force_orders) + " N",
            f"friction power loss      {self.friction_loss_mean:.5f} W (mean)",
            f"corr(torque ripple, K_m) {self.ripple_km_correlation:+.3f} (at orders 1-3)",
            f"corr(torque ripple, F_N) {self.ripple_fn_correlation:+.3f} (at orders 1-3)",
        ]
        return "\n".join(lines)


def analyse(d: BagData, start: float | None = None, end: float | None = None) -> Analysis:
    t0, t1 = steady_window(d, start, end)
    w = (d.time >= t0) & (d.time <= t1)
    theta = d.theta_gear[w]
    if len(theta) < 2 or (theta[-1] - theta[0]) * d.teeth_gear < 2 * math.pi:
        raise InputFileError(f"window [{t0:g}, {t1:g}] s holds less than one mesh period")
    orders = {label: order_amplitudes(theta, x[w], d.teeth_gear)
              for label, x in d.signals.items()}
    fn = d.mesh["normal_force"][w]
    ripple = d.torque_ripple[w]

    def ripple_correlation(x: np.ndarray) -> float:
        # The ripple holds only the controlled orders: compare with x's part there (K_m's
        # jumps put most of its variance far above order 3).
        part = order_component(theta, x, d.teeth_gear)
        if np.std(ripple) == 0 or np.std(part) == 0:
            return float("nan")
        return float(np.corrcoef(ripple, part)[0, 1])

    return Analysis(
        window=(t0, t1),
        orders=orders,
        transmission_error_pp=float(np.ptp(d.mesh["transmission_error"][w])),
        normal_force_pp=float(np.ptp(fn)),
        normal_force_std=float(np.std(fn)),
        friction_loss_mean=float(np.mean(d.mesh["friction_power_loss_mean"][w])),
        # The instantaneous F_N samples alias its steps onto the orders; the DAQ-filtered
        # copy does not.
        normal_force_orders=order_amplitudes(theta, d.mesh["normal_force_daq"][w], d.teeth_gear),
        transmission_error_orders=order_amplitudes(theta, d.mesh["transmission_error_daq"][w],
                                                   d.teeth_gear),
        ripple_km_correlation=ripple_correlation(d.mesh["mesh_stiffness"][w]),
        ripple_fn_correlation=ripple_correlation(fn),
        mesh_frequency=float(np.mean(d.gear_speed[w]) * d.teeth_gear / (2 * math.pi)),
    )


def psd(x: np.ndarray, rate: float, resolution: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD [unit^2/Hz] with Hann segments of 1/resolution s, 50 % overlap."""
    nperseg = min(len(x), round(rate / resolution))
    from scipy import signal  # 0.7 s to import: only where a PSD is drawn

    return signal.welch(x, fs=rate, window="hann", nperseg=nperseg, noverlap=nperseg // 2)


def figures(runs: dict[str, BagData], windows: dict[str, tuple[float, float]],
            out: Path) -> list[Path]:
    """PNG figures in the spirit of the paper's Figs. 6-10, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"--out {out}: cannot create: {exc.strerror}") from None
    written = []

    def window(name: str) -> np.ndarray:
        t0, t1 = windows[name]
        return (runs[name].time >= t0) & (runs[name].time <= t1)

    fig, axes = plt.subplots(3, 2, figsize=(11, 10))
    for ax, (label, _, _, unit) in zip(axes.flat, SIGNALS, strict=True):
        ref, ref_name = DB_REFERENCES[unit]
        for name, d in runs.items():
            f, p = psd(d.signals[label][window(name)], d.rate)
            ax.plot(f, 10 * np.log10(np.maximum(p, 1e-300) / ref**2), label=name, lw=0.9)
        ax.set_xlim(0, 1000)
        ax.set_title(f"PSD of {label}")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"dB re {ref_name}/sqrt(Hz)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(save_figure(fig, out / "psd.png", plt))

    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    periods = 3
    mesh_hz = {name: float(np.mean(d.gear_speed[window(name)])) * d.teeth_gear / (2 * math.pi)
               for name, d in runs.items()}
    for name, d in runs.items():
        w = np.nonzero(window(name))[0]
        n = round(periods * d.rate / mesh_hz[name])
        span = w[-n:]
        t = (d.time[span] - d.time[span[0]]) * 1e3
        axes[0, 0].plot(t, d.mesh["transmission_error"][span] * 1e6, label=name)
        axes[0, 1].plot(t, d.mesh["normal_force"][span], label=name)
        axes[1, 0].plot(t, d.torque_ripple[span], label=f"ripple {name}")
        axes[1, 1].plot(t, d.mesh["friction_power_loss"][span], label=name)
    name0 = next(iter(runs))
    first = runs[name0]
    w = np.nonzero(window(name0))[0][-round(periods * first.rate / mesh_hz[name0]):]
    km = axes[1, 0].twinx()
    km.plot((first.time[w] - first.time[w[0]]) * 1e3, first.mesh["mesh_stiffness"][w] / 1e8,
            "k:", label="K_m")
    km.set_ylabel("K_m [1e8 N/m]")
    for ax, title, unit in ((axes[0, 0], "transmission error", "um"),
                            (axes[0, 1], "normal contact force F_N", "N"),
                            (axes[1, 0], "torque ripple y and mesh stiffness", "N m"),
                            (axes[1, 1], "sliding friction power loss", "W")):
        ax.set_title(title)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(save_figure(fig, out / "time.png", plt))
    return written


def save_figure(fig, path: Path, plt) -> Path:
    """Write a figure as PNG (110 dpi, the package's figures) and close it."""
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
