"""Blocks transport puts no tones between the orders: B on the realistic rig.

The FxLMS answers each block with one set of harmonic coefficients. Stepped once per
block, or carrying the weights' own motion at multiples of the mesh frequency, they
modulate the ripple into lines at the orders +- the block rate (docs/graph.md). The
motor's ramp and the FxLMS's mesh-period mean keep those lines within 3 dB of the
sensors' floor in the controlled y_g'' PSD.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.core.resources import config_dir
from gear_whine_ros.studies import analysis

pytestmark = pytest.mark.slow  # 10 s of the realistic rig

DURATION = 10.0  # [s]: 84 segments of a 5 Hz Welch estimate (half overlapping) over 1.5-10 s
BLOCK_RATE = 500.0  # [Hz]: blocks of 20 at 10 kHz
# The orders 1-3 of mesh 200 Hz +- the block rate, and the block rate itself.
LINES = (100.0, 300.0, 500.0, 700.0, 900.0, 1100.0)


def test_b_leaves_no_block_rate_lines_above_the_floor(tmp_path: Path) -> None:
    bag = tmp_path / "b"
    assert cli_main(["simulate", "--config", str(config_dir() / "realistic.yaml"),
                     "--controller", "B", "--duration", str(DURATION), "--out",
                     str(bag)]) == 0
    d = analysis.load(bag)
    on = d.time >= 1.5
    f, psd = signal.welch(d.signals["y_g_ddot"][on], fs=d.rate, nperseg=round(d.rate / 5))
    mesh = analysis.analyse(d, 1.5, float(d.time[-1])).mesh_frequency
    near_an_order = np.any([np.abs(f - k * mesh) < 15.0 for k in range(1, 8)], axis=0)
    floor = np.median(psd[(f > 50.0) & (f < 1500.0) & ~near_an_order])
    above = {line: 10 * np.log10(psd[np.abs(f - line) <= 5.0].max() / floor)
             for line in LINES}
    print("\n" + ", ".join(f"{k:g} Hz {v:+.1f} dB" for k, v in above.items()))
    assert max(above.values()) <= 3.0, above
