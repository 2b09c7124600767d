"""Order tracking of non-stationary runs (run-ups, load changes) from a rig bag (no ROS).

The record is cut into blocks of BLOCK_PERIODS whole mesh periods by the encoder angle;
in each, every signal is demodulated at the mesh orders by the encoder's mesh phase
(analysis.order_amplitudes' measure, the mean removed per block), and the block is
placed at its mean time and mean mesh frequency. That gives:

* order cuts: each order's amplitude against speed (rpm of the drive-shaft gear);
* a Campbell diagram: short-time spectra against rpm, the orders' lines and the rig's
  natural frequencies drawn over them, so a resonance crossing shows where an order's
  line meets a mode's;
* for a controlled run and its uncontrolled twin (the same profiles), the attenuation
  of each order against speed, per band of mesh frequency and over the whole sweep
  (power-averaged: the ratio of the mean squared amplitudes), beside an estimate of what
  a first-order canceller of the FxLMS's time constant reaches while the disturbance
  moves (tracking_estimate; the FxLMS measures 5-8 dB above it in a 20 Hz/s run-up, so
  it is the tracking error's scale, not a bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.studies.analysis import (
    DB_REFERENCES,
    ORDERS,
    UNITS,
    BagData,
    block_phasors,
    save_figure,
)

BLOCK_PERIODS = 10  # mesh periods per block: 50 ms at 200 Hz, the speed moves 1 Hz in it
NON_STATIONARY = 0.05  # a relative speed range above this is a run-up or run-down
BAND_HZ = 20.0  # [Hz] of mesh frequency per band of the attenuation table
SHORT_OF_DB = 10.0  # bands below this are named


@dataclass(frozen=True)
class OrderTrack:
    """Blocks of a run: their times, speeds and order phasors per signal."""

    time: np.ndarray  # [s] mean time of each block
    mesh_frequency: np.ndarray  # [Hz] its mean mesh frequency
    phasors: dict[str, np.ndarray]  # label -> (blocks, len(ORDERS)) complex amplitudes
    teeth_gear: int

    @property
    def rpm(self) -> np.ndarray:
        """Drive-shaft gear speed [1/min] of each block."""
        return self.mesh_frequency * 60.0 / self.teeth_gear


def speed_range(d: BagData, skip: float = 0.5) -> tuple[float, float]:
    """Lowest and highest mesh frequency [Hz] after `skip` s (each a mesh period's mean)."""
    f = d.gear_speed[d.time >= skip] * d.teeth_gear / (2 * math.pi)
    n = max(1, round(d.rate / max(float(np.median(f)), 1.0)))
    if len(f) < n:
        raise InputFileError("the bag is too short for order tracking")
    mean = np.convolve(f, np.ones(n) / n, "valid")
    return float(mean.min()), float(mean.max())


def is_non_stationary(d: BagData) -> bool:
    lo, hi = speed_range(d)
    return hi - lo > NON_STATIONARY * 0.5 * (hi + lo)


def order_track(d: BagData, block_periods: int = BLOCK_PERIODS) -> OrderTrack:
    """Each signal's order phasors per block of whole mesh periods (module docstring)."""
    labels = tuple(d.signals)
    whole, block, count, phasors = block_phasors(d.theta_gear, d.teeth_gear,
                                                 [d.signals[k] for k in labels], ORDERS,
                                                 block_periods)
    if not np.any(whole):
        raise InputFileError(f"the bag holds less than {block_periods} mesh periods")
    time = np.bincount(block, d.time[whole]) / count
    mesh = np.bincount(block, d.gear_speed[whole]) / count * d.teeth_gear / (2 * math.pi)
    return OrderTrack(time, mesh, dict(zip(labels, phasors, strict=True)), d.teeth_gear)


@dataclass(frozen=True)
class SpeedAttenuation:
    """A controlled run against its uncontrolled twin, order by order against speed."""

    label: str
    bands: np.ndarray  # [Hz] lower edge of each band of mesh frequency
    by_band: np.ndarray  # (bands, orders) [dB], power-averaged within the band
    sweep: np.ndarray  # (orders,) [dB] over every block after `skip`
    skip: float  # [s]
    blocks: int
    tracking: np.ndarray | None = None  # (bands, orders) [dB] tracking_estimate's, if given
    time_constant: float | None = None  # [s] of the adaptation it assumes


def tracking_estimate(baseline: OrderTrack, label: str, time_constant: float,
                   times: np.ndarray) -> np.ndarray:
    """The attenuation [dB] a first-order canceller of `time_constant` [s] reaches while
    the disturbance moves, at each block (an estimate: docs/studies.md, run-ups): a
    first-order tracking loop lags a phasor D(t)
    by tau dD/dt, so its residual is tau |dD/dt| / |D|, and the attenuation
    -20 log10(tau |dD/dt| / |D|) (from the uncontrolled twin's phasors; capped at 60 dB
    where D barely moves). For the FxLMS tau = 2 / kappa (control/fxlms.py)."""
    d = baseline.phasors[label]
    rate = np.abs(np.gradient(d, baseline.time, axis=0)) / np.maximum(np.abs(d), 1e-300)
    bound = -20 * np.log10(np.maximum(time_constant * rate, 1e-3))
    keep = np.searchsorted(baseline.time, times)
    return bound[np.clip(keep, 0, len(bound) - 1)]


def attenuation_vs_speed(controlled: OrderTrack, baseline: OrderTrack, label: str,
                         skip: float = 1.0, band: float = BAND_HZ,
                         time_constant: float | None = None) -> SpeedAttenuation:
    """Per band of mesh frequency and over the sweep after `skip` s: 10 log10 of the
    baseline's mean |D_h|^2 over the controlled run's mean |E_h|^2. The blocks are
    paired by index (the twin runs follow the same profiles, block for block). With a
    time constant, each band's tracking_estimate too (the median over its blocks)."""
    n = min(len(controlled.time), len(baseline.time))
    if n == 0:
        raise InputFileError("no whole blocks to compare")
    if np.max(np.abs(controlled.time[:n] - baseline.time[:n])) > 0.05:
        raise InputFileError("the two runs' blocks fall at other times: not twins (the "
                             "same profiles and start)")
    keep = controlled.time[:n] >= skip
    if not np.any(keep):
        raise InputFileError(f"no blocks after {skip:g} s")
    e = np.abs(controlled.phasors[label][:n][keep]) ** 2
    d = np.abs(baseline.phasors[label][:n][keep]) ** 2
    f = baseline.mesh_frequency[:n][keep]
    edges = np.arange(math.floor(f.min() / band) * band, f.max() + band, band)
    bound = (None if time_constant is None else
             tracking_estimate(baseline, label, time_constant, baseline.time[:n][keep]))
    rows, lows, bounds = [], [], []
    for lo in edges[:-1]:
        m = (f >= lo) & (f < lo + band)
        if np.any(m):
            rows.append(10 * np.log10(d[m].mean(axis=0) / e[m].mean(axis=0)))
            lows.append(lo)
            if bound is not None:
                bounds.append(np.median(bound[m], axis=0))
    return SpeedAttenuation(label, np.array(lows), np.array(rows),
                            10 * np.log10(d.mean(axis=0) / e.mean(axis=0)), skip,
                            int(np.count_nonzero(keep)),
                            np.array(bounds) if bound is not None else None, time_constant)


def table(att: SpeedAttenuation) -> str:
    """The attenuation table, the bands short of SHORT_OF_DB marked."""
    lines = [f"attenuation of {att.label} against the uncontrolled twin, by mesh frequency "
             f"(power-averaged, blocks of {BLOCK_PERIODS} mesh periods after {att.skip:g} s):",
             "mesh band [Hz]   order 1   order 2   order 3"
             + (f"   tracking estimate at tau {att.time_constant:g} s, orders 1 / 2 / 3"
                if att.tracking is not None else "")]
    for i, (lo, row) in enumerate(zip(att.bands, att.by_band, strict=True)):
        short = [str(h) for h, a in zip(ORDERS, row, strict=True) if a < SHORT_OF_DB]
        bound = ("   " + " / ".join(f"{b:5.1f}" for b in att.tracking[i])
                 if att.tracking is not None else "")
        lines.append(f"{lo:5.0f}-{lo + BAND_HZ:<5.0f}     "
                     + "  ".join(f"{a:8.1f}" for a in row) + bound
                     + (f"   < {SHORT_OF_DB:g} dB at order {', '.join(short)}" if short else ""))
    lines.append("whole sweep      " + "  ".join(f"{a:8.1f}" for a in att.sweep)
                 + f"   ({att.blocks} blocks)")
    return "\n".join(lines)


def figures(tracks: dict[str, OrderTrack], data: dict[str, BagData], out: Path,
            label: str = "y_g_ddot", modes: np.ndarray | None = None,
            attenuation: SpeedAttenuation | None = None) -> list[Path]:
    """order_cuts.png; campbell.png of the first run (campbell_baseline.png of the
    second); attenuation_vs_speed.png with an attenuation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"--out {out}: cannot create: {exc.strerror}") from None
    ref, ref_name = DB_REFERENCES[UNITS[label]]
    written = []
    fig, axes = plt.subplots(len(ORDERS), 1, figsize=(10, 8), sharex=True)
    for i, (ax, h) in enumerate(zip(axes, ORDERS, strict=True)):
        for name, track in tracks.items():
            amps = np.abs(track.phasors[label][:, i])
            ax.plot(track.rpm, 20 * np.log10(np.maximum(amps, 1e-300) / ref), lw=0.8,
                    label=name)
        ax.set_ylabel(f"order {h} [dB re {ref_name}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(f"Order cuts of {label}")
    axes[-1].set_xlabel("gear speed [rpm]")
    fig.tight_layout()
    written.append(save_figure(fig, out / "order_cuts.png", plt))

    for i, (name, d) in enumerate(data.items()):  # the bag, then its baseline if given
        written.append(_campbell(d, label, modes, name,
                                 out / ("campbell.png" if i == 0 else "campbell_baseline.png"),
                                 plt))
    if attenuation is not None:
        fig, ax = plt.subplots(figsize=(10, 4.5))
        for i, h in enumerate(ORDERS):
            ax.plot(attenuation.bands + BAND_HZ / 2, attenuation.by_band[:, i], "o-",
                    label=f"order {h} (sweep {attenuation.sweep[i]:.1f} dB)")
        ax.axhline(SHORT_OF_DB, color="grey", ls="--", lw=0.8)
        ax.set_xlabel("mesh frequency [Hz]")
        ax.set_ylabel("attenuation [dB]")
        ax.set_title(f"{label}: controlled run against its uncontrolled twin")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(save_figure(fig, out / "attenuation_vs_speed.png", plt))
    return written


def _campbell(d: BagData, label: str, modes: np.ndarray | None, name: str, path: Path,
              plt) -> Path:
    """Short-time spectra (Hann, 0.1 s, half overlap) against rpm, dB re the reference."""
    ref, ref_name = DB_REFERENCES[UNITS[label]]
    x = d.signals[label]
    n = round(0.1 * d.rate)
    starts = np.arange(0, len(x) - n, n // 2)
    if len(starts) < 2:
        raise InputFileError("the bag is too short for a Campbell diagram")
    window = np.hanning(n)
    spectra = np.array([np.abs(np.fft.rfft((x[s:s + n] - x[s:s + n].mean()) * window))
                        * 2 / window.sum() for s in starts])
    freq = np.fft.rfftfreq(n, 1 / d.rate)
    rpm = np.array([np.mean(d.gear_speed[s:s + n]) for s in starts]) * 60 / (2 * math.pi)
    order = np.argsort(rpm)
    fig, ax = plt.subplots(figsize=(10, 6))
    level = 20 * np.log10(np.maximum(spectra[order].T, 1e-300) / ref)
    top = float(np.max(level))
    mesh = ax.pcolormesh(rpm[order], freq, level, shading="nearest", cmap="viridis",
                         vmin=top - 80, vmax=top)
    fig.colorbar(mesh, ax=ax, label=f"dB re {ref_name}")
    span = np.array([rpm.min(), rpm.max()])
    for h in ORDERS:
        ax.plot(span, span * d.teeth_gear / 60 * h, "w--", lw=0.8)
        ax.text(span[1], span[1] * d.teeth_gear / 60 * h, f" {h}", color="k", fontsize=8)
    for f in (modes if modes is not None else ()):
        if 0 < f < 1000:
            ax.axhline(f, color="r", ls=":", lw=0.9)
            ax.text(span[0], f, f"mode {f:.0f} Hz", color="r", fontsize=8, va="bottom")
    ax.set_ylim(0, 1000)
    ax.set_xlabel("gear speed [rpm]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"Campbell diagram of {label}, {name} (orders dashed, natural "
                 "frequencies dotted)")
    fig.tight_layout()
    return save_figure(fig, path, plt)
