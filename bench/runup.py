"""Benchmark: controller B through run-ups, with and without a learned weight map, and
the warm start on a mapped speed.

Run: python bench/runup.py   (about 15 minutes; prints every table)

1. Learns a map per rig (ideal, config/realistic.yaml) over a slow sweep, mesh 100 ->
   300 Hz at 2 Hz/s (`gear-whine map learn`).
2. Run-ups mesh 100 -> 300 Hz, B on from the start, against their uncontrolled twins:
   over 10 s (20 Hz/s) and 2 s (100 Hz/s) on the ideal rig, over 10 s on the realistic
   one; each without and with the map. The attenuation of y_g'' per order and 20 Hz band
   (`gear-whine analyze --baseline`'s table), after `skip` s.
3. Warm start: B switched on at 1 s at a steady mesh 200 Hz, with and without the map:
   the time from the switch until every order of y_g'' stays 20 dB below the twin's
   (blocks of 2 mesh periods, 10 ms).
"""

from __future__ import annotations

import contextlib
import io
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.core.resources import config_dir
from gear_whine_ros.studies import analysis, order_tracking

REALISTIC = str(config_dir() / "realistic.yaml")
RUNUPS = (  # name, profile, duration [s], skip [s], rig file or None
    ("10 s, 20 Hz/s, ideal", "ramp:100:300:10", 11.0, 1.0, None),
    ("2 s, 100 Hz/s, ideal", "ramp:100:300:2", 3.0, 0.25, None),
    ("10 s, 20 Hz/s, realistic", "ramp:100:300:10", 11.0, 1.0, REALISTIC),
)
WARM_ON = 1.0  # [s]
WARM_BLOCK = 2  # mesh periods
TARGET_DB = 20.0


def gear_whine(*args: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = cli_main(list(args))
    if code != 0:
        raise SystemExit(f"gear-whine {' '.join(args)} failed ({code})")
    return out.getvalue()


def simulate(out: Path, profile: str, duration: float, config: str | None,
             controller: bool, weight_map: Path | None, control_start: float = 0.0) -> Path:
    args = ["simulate", "--duration", f"{duration:g}", "--speed-profile", profile,
            "--out", str(out), "--quiet"]
    if config:
        args += ["--config", config]
    if controller:
        args += ["--controller", "B", "--control-start", f"{control_start:g}"]
        if weight_map is not None:
            args += ["--weight-map", str(weight_map)]
    gear_whine(*args)
    return out


def runup_table(root: Path, maps: dict[str | None, Path]) -> None:
    for index, (name, profile, duration, skip, config) in enumerate(RUNUPS):
        base = analysis.load(simulate(root / f"runup{index}-base", profile, duration, config,
                                      False, None))
        print(f"\nrun-up {name} ({profile}), B from the start, y_g'' attenuation [dB] "
              f"after {skip:g} s:")
        print("mesh band [Hz]   without map: 1 / 2 / 3     with map: 1 / 2 / 3")
        results = []
        for weight_map in (None, maps[config]):
            tag = "map" if weight_map else "nomap"
            run = analysis.load(simulate(root / f"runup{index}-{tag}", profile, duration,
                                         config, True, weight_map))
            results.append(order_tracking.attenuation_vs_speed(
                order_tracking.order_track(run), order_tracking.order_track(base),
                "y_g_ddot", skip=skip))
        plain, mapped = results
        for lo, a, b in zip(plain.bands, plain.by_band, mapped.by_band,
                            strict=True):
            print(f"  {lo:3.0f}-{lo + 20:3.0f}        {a[0]:5.1f} {a[1]:5.1f} {a[2]:5.1f}"
                  f"          {b[0]:5.1f} {b[1]:5.1f} {b[2]:5.1f}")
        print(f"  whole sweep    {_row(plain.sweep)}          {_row(mapped.sweep)}")
        print(f"  lowest band    {_row(plain.by_band.min(axis=0))}          "
              f"{_row(mapped.by_band.min(axis=0))}")


def _row(values: np.ndarray) -> str:
    return " ".join(f"{v:5.1f}" for v in values)


def warm_start(root: Path, weight_map: Path) -> None:
    profile, duration = "constant:200", WARM_ON + 1.0
    base = analysis.load(simulate(root / "warm-base", profile, duration, None, False, None))
    print(f"\nwarm start: B on at {WARM_ON:g} s at mesh 200 Hz; time until every order of "
          f"y_g'' stays {TARGET_DB:g} dB below the twin (blocks of {WARM_BLOCK} mesh periods)")
    for weight_map_used in (None, weight_map):
        run = analysis.load(simulate(root / f"warm-{bool(weight_map_used)}", profile,
                                     duration, None, True, weight_map_used, WARM_ON))
        t, att = _block_attenuation(run, base)
        after = t >= WARM_ON
        good = np.all(att >= TARGET_DB, axis=1) & after
        # The first block from which every later one holds the target.
        bad_after = np.nonzero(after & ~good)[0]
        first = bad_after[-1] + 1 if len(bad_after) else np.nonzero(after)[0][0]
        reached = (t[first] + _half_block(run) - WARM_ON) if first < len(t) else math.nan
        label = "with map   " if weight_map_used else "without map"
        print(f"  {label}: {reached * 1e3:6.1f} ms (attenuation in the last block "
              f"{_row(att[-1])} dB)")


def _half_block(d: analysis.BagData) -> float:
    return WARM_BLOCK * 2 * math.pi / (d.teeth_gear * float(np.mean(d.gear_speed))) / 2


def _block_attenuation(run: analysis.BagData, base: analysis.BagData
                       ) -> tuple[np.ndarray, np.ndarray]:
    def phasors(d: analysis.BagData) -> tuple[np.ndarray, np.ndarray]:
        whole, block, count, (x,) = analysis.block_phasors(
            d.theta_gear, d.teeth_gear, [d.signals["y_g_ddot"]], (1, 2, 3), WARM_BLOCK)
        return np.bincount(block, d.time[whole]) / count, x

    t, e = phasors(run)
    _, d = phasors(base)
    n = min(len(e), len(d))
    return t[:n], 20 * np.log10(np.abs(d[:n]) / np.abs(e[:n]))


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        maps: dict[str | None, Path] = {}
        for config in (None, REALISTIC):
            out = root / f"map-{'realistic' if config else 'ideal'}.csv"
            args = ["map", "learn", "--out", str(out), "--quiet"]
            print(gear_whine(*args, *(["--config", config] if config else []))
                  .strip().splitlines()[-1])
            maps[config] = out
        runup_table(root, maps)
        warm_start(root, maps[None])
    return 0


if __name__ == "__main__":
    sys.exit(main())
