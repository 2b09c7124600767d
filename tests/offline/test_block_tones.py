"""Blocks transport puts no tones between the orders: B on the realistic rig.

The FxLMS answers each block with one set of harmonic coefficients. Stepped once per
block, or carrying the weights' own motion at multiples of the mesh frequency, they
modulate the ripple into lines at the orders +- the block rate (docs/graph.md). The
motor's ramp and the FxLMS's mesh-period mean keep those lines within 3 dB of the
sensors' floor in the controlled y_g'' PSD (studies/block_tones.py measures them; the
graph over the CAN sinks: bench/block_tones.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.core.resources import config_dir
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.block_tones import line_frequencies, lines_above_floor

DURATION = 10.0  # [s]: 84 segments of a 5 Hz Welch estimate (half overlapping) over 1.5-10 s
BLOCK_RATE = 500.0  # [Hz]: blocks of 20 at 10 kHz


def test_the_lines_are_the_orders_plus_and_minus_the_block_rate() -> None:
    # Mesh 200 Hz: 200 +- 500, 400 +- 500, 600 +- 500 and 500 itself.
    assert line_frequencies(200.0, BLOCK_RATE) == (100.0, 300.0, 500.0, 700.0, 900.0,
                                                   1100.0)


@pytest.mark.slow  # 10 s of the realistic rig
def test_b_leaves_no_block_rate_lines_above_the_floor(tmp_path: Path) -> None:
    bag = tmp_path / "b"
    assert cli_main(["simulate", "--config", str(config_dir() / "realistic.yaml"),
                     "--controller", "B", "--duration", str(DURATION), "--out",
                     str(bag)]) == 0
    above = lines_above_floor(analysis.load(bag), BLOCK_RATE)
    print("\n" + ", ".join(f"{k:g} Hz {v:+.1f} dB" for k, v in above.items()))
    assert max(above.values()) <= 3.0, above
