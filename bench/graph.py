"""Benchmarks of the node graph (separate processes, as gear-whine rig starts them).

  python bench/graph.py lockstep [--seconds 2]      10 kHz, controller B, + recorder
  python bench/graph.py realtime [--seconds 60]     rates 1, 2, 5 kHz, controller B

Prints the figures; targets from issue 4: lock-step >= 0.3x real time (moonshot 0.5x);
real time: the highest rate held for 60 s with < 0.1 % missed deadlines and no lost
messages (target >= 2 kHz, moonshot 5 kHz), with sensor-to-command latency p50/p99.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from gear_whine_ros.bag.rig_bag import read_rig_bag
from gear_whine_ros.rig_launcher import run_rig
from gear_whine_ros.rig_report import completeness

DOMAIN = 190


def lockstep(seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        run = run_rig("B", seconds, Path(tmp) / "run", domain_id=DOMAIN, echo=False)
        ticks, counts, missing = completeness(run, read_rig_bag(run.bag))
        s = run.summary
        cpu = ", ".join(f"{k} {v:.2f}" for k, v in run.cpu_s.items() if not math.isnan(v))
        print(f"lockstep 10 kHz, controller B, {seconds:g} s simulated: {s['wall_s']:.2f} s wall"
              f" = {s['real_time_factor']:.3f}x real time (target >= 0.3x, moonshot 0.5x)"
              f"  {'met' if s['real_time_factor'] >= 0.3 else 'NOT met'}")
        print(f"  {ticks} ticks, {sum(counts.values())} messages, missing {missing or 'none'}")
        print(f"  CPU [s] incl. start-up: plant {s['cpu_s']:.2f}, {cpu}")


def realtime(seconds: float, rates: list[float]) -> None:
    best = None
    for rate in rates:
        with tempfile.TemporaryDirectory() as tmp:
            run = run_rig("B", seconds, Path(tmp) / "run", mode="realtime", rate=rate,
                          domain_id=DOMAIN, echo=False)
            _, _, missing = completeness(run, read_rig_bag(run.bag))
        t = run.summary["timing"]
        held = t["miss_fraction"] < 1e-3 and not missing
        print(f"realtime {rate:6.0f} Hz, {seconds:g} s: misses {t['deadline_misses']:.0f}/"
              f"{t['ticks']:.0f} ({100 * t['miss_fraction']:.3f} %), lost "
              f"{sum(missing.values()) if missing else 0}, jitter p99 {t['jitter_p99_us']:.0f} us,"
              f" tick work p50/p99 {t['tick_work_p50_us']:.0f}/{t['tick_work_p99_us']:.0f} us,"
              f" command age p50/p99 {t['command_age_p50_ticks']:.1f}/"
              f"{t['command_age_p99_ticks']:.1f} ticks, latency p50/p99 "
              f"{t['latency_p50_us']:.0f}/{t['latency_p99_us']:.0f} us  "
              f"{'held' if held else 'NOT held'}")
        if held:
            best = rate
    print(f"highest rate held: {best if best else 'none'} Hz (target >= 2000, moonshot 5000)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("lockstep", "realtime"))
    parser.add_argument("--seconds", type=float)
    parser.add_argument("--rates", type=float, nargs="+", default=[1000.0, 2000.0, 5000.0])
    args = parser.parse_args()
    if args.what == "lockstep":
        lockstep(args.seconds or 2.0)
    else:
        realtime(args.seconds or 60.0, args.rates)


if __name__ == "__main__":
    main()
