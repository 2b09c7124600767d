"""What `gear-whine whatif` prints and draws from a what-if (whatif.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.studies.whatif import (
    BLOCK_PERIODS,
    CONVERGED_DB,
    ERROR_FIELDS,
    WhatIf,
    sliding_phasors,
)


def format_table(w: WhatIf, table: str = "") -> str:
    """The what-if's result as printed by `gear-whine whatif`."""
    c, rec = w.config, w.recording
    unit = ERROR_FIELDS[c.error_signal][2]
    lines = [
        f"what-if over {rec.source}: open loop, the recorded plant does not react "
        "(predicted error = d + the table's response to the ripple)",
        f"FxLMS {c.error_signal}, orders {' '.join(map(str, c.harmonics))}, step "
        f"{c.step_size:g} 1/s, leakage {c.leakage:g} 1/s, limit {c.output_limit:g} N m, "
        f"on at {w.control_start:.3f} s" + (f"; table {table}" if table else ""),
        f"window {w.window[0]:.3f}-{w.window[1]:.3f} s, mesh frequency "
        f"{w.mesh_frequency:.3f} Hz (order tracking by the encoder angle)",
        f"{'order':<6s} {'d [' + unit + ']':<13s} {'predicted e':<13s} {'attenuation':>11s} "
        f"{'recorded':>9s}  {f'converged ({CONVERGED_DB:g} dB)':<19s} {'|w| [N m]':>9s} "
        f"{'phase [deg]':>11s}",
    ]
    for o in w.orders:
        settled_text = "not reached" if o.convergence_time is None else (
            f"{o.convergence_time:.3f} s")
        lines.append(f"{o.order:<6d} {o.disturbance:<13.5e} {o.predicted:<13.5e} "
                     f"{o.attenuation_db:8.1f} dB {o.recorded_attenuation_db:6.1f} dB  "
                     f"{settled_text:<19s} {abs(o.weight):9.4f} "
                     f"{math.degrees(np.angle(o.weight)):11.2f}")
    state = (f"DIVERGED at {w.diverged_at:.3f} s (weights frozen, ripple faded out)"
             if w.diverged_at is not None else "did not diverge")
    lines.append(f"controller: {state}; at the output limit {100 * w.at_limit:.1f} % of "
                 "the time" + (" (clipping is not modelled)" if w.at_limit else ""))
    lines.append("recorded ripple: none (baseline)" if rec.control_start is None else
                 f"recorded ripple: from {rec.control_start:.3f} s, its response subtracted "
                 f"({100 * w.unmodelled_ripple:.1f} % rms of it beyond the table's orders "
                 "left in d); 'recorded' = its attenuation against that d")
    lines.append("other signals: not predicted (open loop: only the error signal's "
                 "response to the ripple is modelled)")
    return "\n".join(lines)


def figure(w: WhatIf, out: Path) -> Path:
    """PNG: predicted vs recorded error over time, and the residual of each order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"--out {out}: cannot create: {exc.strerror}") from None
    rec = w.recording
    orders = w.config.harmonics
    fig, (top, middle, bottom) = plt.subplots(3, 1, figsize=(10, 9))
    # Per order, not the waveform: the error signal's broadband rest would hide them.
    recorded = np.abs(sliding_phasors(rec.theta_gear, rec.error, rec.teeth_gear, orders))
    predicted = np.abs(sliding_phasors(rec.theta_gear, w.error, rec.teeth_gear, orders))
    for i, h in enumerate(orders):
        line, = top.semilogy(rec.time, predicted[:, i], lw=0.8, label=f"order {h} predicted")
        top.semilogy(rec.time, recorded[:, i], lw=0.8, ls="--", color=line.get_color(),
                     label=f"order {h} recorded")
    top.set_title(f"{w.config.error_signal} per order (one-period demodulation)")
    top.set_xlabel("time [s]")
    top.set_ylabel(f"[{ERROR_FIELDS[w.config.error_signal][2]}]")
    for i, h in enumerate(orders):
        middle.plot(rec.time, np.hypot(w.weights[:, 2 * i], w.weights[:, 2 * i + 1]),
                    lw=0.8, label=f"order {h}")
    middle.set_title("ripple amplitude per order |w_h|")
    middle.set_xlabel("time [s]")
    middle.set_ylabel("[N m]")
    for ax in (top, middle):
        ax.axvline(w.control_start, color="k", ls=":", lw=0.8)
    times, residual = w.envelope
    for i, h in enumerate(orders):
        bottom.plot(times - w.control_start, residual[:, i], label=f"order {h}")
    bottom.axhline(CONVERGED_DB, color="k", ls=":", lw=0.8)
    bottom.set_title(f"predicted residual per order ({BLOCK_PERIODS} mesh periods per point)")
    bottom.set_xlabel("time after control start [s]")
    bottom.set_ylabel("|E_h| / |D_h| [dB]")
    for ax in (top, middle, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "whatif.png"
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise InputFileError(f"--out {out}: cannot write {path.name}: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return path
