"""Benchmark: `gear-whine sweep` of a 5 speeds x 3 loads x {A, B, C} map on a local Dask
cluster of 1 and of 2 workers (fresh directories, one after the other in one run), the
cost per cell and what that makes on a cluster.

Run: python bench/sweep.py [--keep DIR]   (prints each figure beside its target)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gear_whine_ros.studies.sweep import DURATION, grid, run_sweep

MESH = (120.0, 160.0, 200.0, 240.0, 280.0)
LOADS = (10.0, 20.0, 30.0)
CONTROLLERS = ("A", "B", "C")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--keep", metavar="DIR", help="keep the 2-worker sweep here")
    args = parser.parse_args()
    cells = grid(MESH, LOADS, CONTROLLERS)
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            out = (Path(args.keep) if args.keep and workers == 2
                   else Path(tmp) / f"w{workers}")
            result = run_sweep(cells, out, workers=workers, log=lambda *_: None)
            walls[workers] = result.wall_time
            if workers == 1:
                reference = (out / "results.csv").read_bytes()
            same = (out / "results.csv").read_bytes() == reference
        per_cell = walls[1] / len(cells)
    print(f"{'figure':58s} {'measured':>10s}  target")
    print(f"{f'sweep, {len(cells)} cells ({DURATION:g} s runs), 1 worker':58s} "
          f"{walls[1]:8.1f} s  -")
    print(f"{'  2 workers':58s} {walls[2]:8.1f} s  -")
    print(f"{'  speed-up 1 -> 2 workers':58s} {walls[1] / walls[2]:8.2f} x  >= 1.7 x")
    print(f"{'  results identical (1 and 2 workers)':58s} {same!s:>10s}  True")
    print(f"{'cost per cell (1 worker, cluster start included)':58s} {per_cell:8.2f} s  -")
    print(f"{'cells per worker-hour':58s} {3600 / per_cell:8.0f}    -")
    return 0


if __name__ == "__main__":
    sys.exit(main())
