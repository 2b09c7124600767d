"""Benchmark: offline closed loop plant + PID + FxLMS at 10 kHz, and `gear-whine reproduce`.

Run: python bench/control.py   (prints each figure beside its target)
Each real-time factor is the best of three repetitions (the machine is noisy).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies.reproduce import run_study

DURATION = 5.0


def closed_loop_rtf(controller: str, out: Path | None = None) -> float:
    signal = CONTROLLERS[controller]
    control = Control(FxlmsConfig(error_signal=signal),
                      load_secondary_path(secondary_path_file(signal)))
    best = 0.0
    for i in range(3):
        bag = None if out is None else out / f"{controller}{i}"
        result = simulate(RigParameters(), DURATION, out=bag, progress=False, keep_rows=False,
                          control=control)
        best = max(best, result.real_time_factor)
    return best


def main() -> int:
    simulate(RigParameters(), 0.1, progress=False)  # load the compiled code
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for controller in CONTROLLERS:
            rows.append((f"closed loop PID + FxLMS {controller}, 10 kHz, no bag",
                         closed_loop_rtf(controller), ">= 5 x"))
        rows.append(("closed loop PID + FxLMS B, 10 kHz, with bag",
                     closed_loop_rtf("B", Path(tmp)), ">= 5 x"))
        start = time.perf_counter()
        run_study(Path(tmp) / "study", log=lambda *_: None)
        study = time.perf_counter() - start
    print(f"{'figure':55s} {'measured':>10s}  target")
    for name, value, target in rows:
        print(f"{name:55s} {value:8.2f} x  {target}")
    print(f"{'gear-whine reproduce (identify + 4 runs + report)':55s} {study:8.2f} s  -")
    return 0


if __name__ == "__main__":
    sys.exit(main())
