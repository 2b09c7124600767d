"""Benchmark: the offline closed loop on the realistic rig beside the ideal one, and
`gear-whine robustness`.

Run: python bench/robustness.py [--skip-study]   (prints each figure beside its target)
The two rigs alternate within one run, each real-time factor the best of three (the
machine is noisy: the ratio is what to compare).
"""

from __future__ import annotations

import argparse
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
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies.robustness import Rig, load_preset, run_robustness
from gear_whine_ros.studies.robustness_report import write

DURATION = 5.0


def closed_loop_rtf(rig: Rig, transport: Transport) -> float:
    signal = CONTROLLERS["B"]
    control = Control(FxlmsConfig(error_signal=signal, path_gain_error=rig.path_gain_error,
                                  path_phase_error=rig.path_phase_error),
                      load_secondary_path(secondary_path_file(signal, transport.blocks)))
    result = simulate(RigParameters(), DURATION, progress=False, keep_rows=False,
                      control=control, transport=transport, **rig.hardware)
    return result.real_time_factor


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-study", action="store_true",
                        help="only the closed loop, not gear-whine robustness")
    args = parser.parse_args()
    rigs = (Rig("ideal"), load_preset())
    rows = []
    for transport in (Transport(), Transport("samples")):
        for rig in rigs:  # load the compiled code
            simulate(RigParameters(), 0.1, progress=False, transport=transport, **rig.hardware)
        best = {rig.name: 0.0 for rig in rigs}
        for _ in range(3):
            for rig in rigs:
                best[rig.name] = max(best[rig.name], closed_loop_rtf(rig, transport))
        for rig in rigs:
            rows.append((f"closed loop PID + FxLMS B, {rig.name} rig, "
                         f"{transport.transport}", f"{best[rig.name]:8.2f} x", ">= 10 x"))
        rows.append((f"  preset / ideal ({transport.transport})",
                     f"{best['preset'] / best['ideal']:8.2f}", "-"))
    if not args.skip_study:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            study = run_robustness(Path(tmp) / "robustness", log=lambda *_: None, workers=2)
            write(study, Path(tmp) / "robustness")
            rows.append((f"gear-whine robustness ({len(study.runs)} runs, 2 workers)",
                         f"{time.perf_counter() - start:8.1f} s", "-"))
    print(f"{'figure':58s} {'measured':>10s}  target")
    for name, value, target in rows:
        print(f"{name:58s} {value:>10s}  {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
