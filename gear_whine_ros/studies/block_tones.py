"""Lines at the mesh orders +- the block rate in a controlled PSD (no ROS).

With blocks the FxLMS answers each block with one set of harmonic coefficients; stepped
once per block, or carrying the weights' own motion, they would modulate the ripple into
lines at h f_mesh +- the block rate (docs/graph.md). This measures each such line's
height over the PSD's floor: a Welch estimate at 5 Hz resolution of the signal after
`start`, the floor the median between 50 and 1500 Hz away from the mesh orders.
"""

from __future__ import annotations

import numpy as np

from gear_whine_ros.studies import analysis

RESOLUTION = 5.0  # [Hz] of the Welch estimate
ORDER_GUARD = 15.0  # [Hz] around each mesh order kept out of the floor
LINE_HALF_WIDTH = 5.0  # [Hz] where a line is looked for


def line_frequencies(mesh_frequency: float, block_rate: float,
                     orders: tuple[int, ...] = analysis.ORDERS) -> tuple[float, ...]:
    """|h f_mesh +- the block rate| for the orders, and the block rate itself [Hz]."""
    lines = [block_rate]
    for h in orders:
        lines += [abs(h * mesh_frequency - block_rate), h * mesh_frequency + block_rate]
    kept: list[float] = []
    for f in sorted(lines):  # coinciding lines (400 - 500 and 600 - 500 Hz) are one
        if not kept or f - kept[-1] > LINE_HALF_WIDTH:
            kept.append(round(f, 1))
    return tuple(kept)


def lines_above_floor(d: analysis.BagData, block_rate: float, label: str = "y_g_ddot",
                      start: float = 1.5) -> dict[float, float]:
    """Each line's PSD maximum over the floor [dB], by its frequency [Hz]."""
    from scipy import signal  # 0.7 s to import: only here

    on = d.time >= start
    f, psd = signal.welch(d.signals[label][on], fs=d.rate, nperseg=round(d.rate / RESOLUTION))
    mesh = analysis.analyse(d, start, float(d.time[-1])).mesh_frequency
    near_an_order = np.any([np.abs(f - k * mesh) < ORDER_GUARD for k in range(1, 8)], axis=0)
    floor = np.median(psd[(f > 50.0) & (f < 1500.0) & ~near_an_order])
    return {line: float(10 * np.log10(psd[np.abs(f - line) <= LINE_HALF_WIDTH].max() / floor))
            for line in line_frequencies(mesh, block_rate)}
