"""Benchmark: blocks against samples, and the block-rate lines offline and over CAN.

Run: python bench/block_tones.py   (about 10 minutes; prints both tables)

1. Each controller's own error at mesh orders 1-3 with blocks and with samples: the
   table of `gear-whine reproduce` ("Samples against blocks transport"), from a study
   run into a temporary directory.
2. Controller B on config/realistic.yaml's rig for 10 s, blocks of 20: the height of
   the lines at the mesh orders +- the block rate (500 Hz) over the floor of the
   controlled y_g'' PSD (studies/block_tones.py), offline and in the lock-step graph
   with the FxLMS's torque going to an emulated ODrive and to an emulated CiA 402 drive
   over the in-process CAN bus (the drive ramps each set of coefficients across the
   interval to the next, drive/drive_command.py).
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.core.resources import config_dir
from gear_whine_ros.graph.rig_launcher import run_rig
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.block_tones import lines_above_floor
from gear_whine_ros.studies.reproduce import BLOCKS, STUDY, run_study

DURATION = 10.0  # [s]
BLOCK_RATE = 500.0  # [Hz]: blocks of 20 at 10 kHz
SINKS = {"odrive": "      sink: odrive\n",
         "cia402": "      sink: cia402\n      node_id: 5\n      rated_torque: 50.0\n"}


def transports_table(root: Path) -> None:
    study = run_study(root / "study", log=lambda *_: None)
    c = study.transports
    print("own error at orders 1 / 2 / 3 [dB], and the time to stay below -20 dB:")
    print("controller   samples                              blocks")
    for run in ("A", "B", "C", "D"):
        cells = []
        for transport in (STUDY.transport, BLOCKS.transport):
            t = c.convergence[run, transport]
            cells.append(" / ".join(f"{a:6.1f}" for a in c.attenuation[run, transport])
                         + f", {'never' if t is None else f'{t:.3f} s'}")
        print(f"{run:12s} {cells[0]:36s} {cells[1]}")


def tones_table(root: Path) -> None:
    realistic = config_dir() / "realistic.yaml"
    print(f"\nB on the realistic rig, {DURATION:g} s, blocks of 20: lines over the floor of "
          "y_g'' [dB]")
    runs = {}
    offline = root / "offline"
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli_main(["simulate", "--config", str(realistic), "--controller", "B",
                         "--duration", f"{DURATION:g}", "--out", str(offline), "--quiet"])
    if code != 0:
        raise SystemExit("the offline run failed")
    runs["offline"] = offline
    for name, sink in SINKS.items():
        params = root / f"{name}.yaml"
        params.write_text((realistic.read_text() + "\n") + "fxlms_node:\n  ros__parameters:\n"
                          "    drive:\n" + sink)
        run = run_rig("B", DURATION, root / name, params=params, echo=False)
        if any(code != 0 for code in run.exit_codes.values()):
            raise SystemExit(f"the graph over {name} failed: {run.exit_codes}")
        runs[f"graph, {name}"] = run.bag
    for name, bag in runs.items():
        above = lines_above_floor(analysis.load(bag), BLOCK_RATE)
        print(f"  {name:15s} " + ", ".join(f"{f:g} Hz {v:+.1f}" for f, v in above.items())
              + f"   (highest {max(above.values()):+.1f} dB)")


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        transports_table(Path(tmp))
        tones_table(Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
