"""Benchmarks of the node graph (separate processes, as gear-whine rig starts them).

  python bench/graph.py lockstep [--seconds 5] [--blocks 1 5 10 20]
  python bench/graph.py realtime [--seconds 60] [--blocks 1 5 10 20] [--rates ...]
                                 [--runs K] [--load N]

Controller B, with the recorder. For each block size (blocks transport) and for samples
transport: lock-step, the real-time factor at 10 kHz, the nodes as separate processes
and composed (rig_container); real time, the highest sensor rate held (rig/realtime.py:
< 0.1 % late blocks, no stale block, command age p99 <= 1 block, no sample missing in
the bag) in each of K runs in a row, every run printed, trying the rates from the
highest down (those of at most MAX_BLOCK_RATE blocks per second). `--load N`: N
CPU-bound processes at normal priority for the whole of every run (core/cpu_load.py),
stopped by their PIDs after it. CPU per process [s] over the run, start-up included.
Targets: 10 kHz held with the default block (moonshot 20 kHz); lock-step >= 3x;
samples transport lock-step >= 0.3x.

The interpreter that runs this runs every node too, so the venv picks the ROS 2
distribution: `.venv/bin/python bench/graph.py ...` on Kilted, `.venv-jazzy/bin/python
bench/graph.py ...` on Jazzy (scripts/venv.sh sets both up). The first line printed
names the interpreter and its rclpy wheels.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
from importlib import metadata
from pathlib import Path

from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.core.cpu_load import cpu_load
from gear_whine_ros.core.errors import GearWhineError
from gear_whine_ros.graph.rig_launcher import RigRun, run_rig
from gear_whine_ros.rig.realtime import held, verdict
from gear_whine_ros.studies.rig_report import completeness, shortfall

DOMAINS = iter(range(190, 233))  # a fresh ROS domain per run: a graph that just ended
#                                  stays in its domain's discovery for a while
RATES = (20_000.0, 15_000.0, 10_000.0, 5_000.0, 2_000.0, 1_000.0)
# Blocks per second tried at most: each block costs the plant about 0.25 ms of publishing
# and integrating, so beyond this a run only shows how far behind it falls.
MAX_BLOCK_RATE = 4000.0


def _cpu(run: RigRun) -> str:
    cpu = {"plant": run.summary.get("cpu_s", math.nan)}
    cpu.update({k.removesuffix("_node"): v for k, v in run.cpu_s.items() if not math.isnan(v)})
    return ", ".join(f"{k} {v:.1f}" for k, v in cpu.items())


def _ros_wheels() -> str:
    """This interpreter and its rclpy wheels (ros-rclpy, and ros-jazzy-rclpy on Jazzy)."""
    wheels = sorted(f"{d.metadata['Name']} {d.version}" for d in metadata.distributions()
                    if re.fullmatch(r"ros(-[a-z]+)?-rclpy", d.metadata["Name"] or ""))
    return f"{sys.executable}: {', '.join(wheels) or 'no rclpy wheel'}"


def _setups(blocks: list[int]) -> list[tuple[str, str, int | None]]:
    """(label, transport, block size) of the runs: the block sizes, then samples."""
    return [(f"blocks of {n}", "blocks", n) for n in blocks] + [("samples", "samples", None)]


def lockstep(seconds: float, blocks: list[int]) -> None:
    for label, transport, size in _setups(blocks):
        for compose in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                run = run_rig("B", seconds, Path(tmp) / "run", domain_id=next(DOMAINS), echo=False,
                              transport=transport, block_size=size, compose=compose)
                _, _, missing = completeness(run, read_rig_bag(run.bag))
            s = run.summary
            how = "composed" if compose else "processes"
            print(f"lockstep 10 kHz, {label:13s} {how:9s}: {s['real_time_factor']:.3f}x real "
                  f"time ({s['ticks']} ticks in {s['wall_s']:.2f} s), "
                  f"{'complete' if not missing else f'MISSING {missing}'}; CPU [s] {_cpu(run)}",
                  flush=True)


def _realtime_run(label: str, transport: str, size: int | None, rate: float,
                  seconds: float, load: int) -> bool:
    """One real-time run under `load`, its figures and verdict printed; held?"""
    with tempfile.TemporaryDirectory() as tmp, cpu_load(load):
        try:
            run = run_rig("B", seconds, Path(tmp) / "run", mode="realtime", rate=rate,
                          domain_id=next(DOMAINS), echo=False, transport=transport,
                          block_size=size)
        except GearWhineError as exc:  # a speed loop too slow, a run far behind
            print(f"realtime {rate:6.0f} Hz, {label}: NOT held ({exc})", flush=True)
            return False
        # Counted, not decoded: a 10-minute bag decoded outgrew the machine's 24 GB.
        ticks = int(run.summary.get("ticks", 0))
        missing = shortfall(ticks, {t.name: t.count for t in read_bag(run.bag).topics.values()})
    t = run.summary["timing"]
    lost = sum(max(n, 0) for n in missing.values())
    print(f"realtime {rate:6.0f} Hz, {label}, {seconds:g} s, load {load}: "
          f"{t['deadline_misses']:.0f}/{t['blocks']:.0f} blocks late "
          f"({100 * t['miss_fraction']:.3f} %), {t['stale_blocks']:.0f} stale, {lost} samples "
          f"lost of {ticks}, jitter p99/p99.9/max {t['jitter_p99_us']:.0f}/"
          f"{t['jitter_p999_us']:.0f}/{t['jitter_max_us']:.0f} us, block work p50/p99/max "
          f"{t['block_work_p50_us']:.0f}/{t['block_work_p99_us']:.0f}/"
          f"{t['block_work_max_us']:.0f} us, command age p50/p99 {t['command_age_p50']:.1f}/"
          f"{t['command_age_p99']:.1f}"
          f" blocks ({t['late_commands']:.0f} late), latency p50/p99 "
          f"{t['latency_p50_us']:.0f}/{t['latency_p99_us']:.0f} us; CPU [s] {_cpu(run)}; "
          f"{verdict(t, rate, lost).split(':')[0]}", flush=True)
    return held(t, lost)


def realtime(seconds: float, blocks: list[int], rates: list[float], runs: int,
             load: int) -> None:
    for label, transport, size in _setups(blocks):
        best = None
        tried = sorted((r for r in rates if r / (size or 1) <= MAX_BLOCK_RATE), reverse=True)
        if not tried:
            print(f"realtime, {label}: no rate of at most {MAX_BLOCK_RATE:g} blocks/s "
                  "asked for, not run", flush=True)
            continue
        for rate in tried:
            # Every run of the series, not the best one: a VM's steal time varies.
            verdicts = [_realtime_run(label, transport, size, rate, seconds, load)
                        for _ in range(runs)]
            print(f"realtime {rate:6.0f} Hz, {label}, load {load}: held in "
                  f"{sum(verdicts)} of {runs} runs", flush=True)
            if all(verdicts):
                best = rate
                break
        print(f"highest rate held in every run, {label}, load {load}: "
              f"{f'{best:g} Hz' if best else 'none'}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("lockstep", "realtime"))
    parser.add_argument("--seconds", type=float)
    parser.add_argument("--blocks", type=int, nargs="+", default=[1, 5, 10, 20])
    parser.add_argument("--rates", type=float, nargs="+", default=list(RATES))
    parser.add_argument("--runs", type=int, default=1, help="real time: runs per rate")
    parser.add_argument("--load", type=int, default=0,
                        help="real time: CPU-bound processes at normal priority meanwhile")
    args = parser.parse_args()
    if args.runs < 1 or args.load < 0:
        parser.error("--runs must be >= 1 and --load >= 0")
    print(_ros_wheels(), flush=True)
    if args.what == "lockstep":
        lockstep(args.seconds or 5.0, args.blocks)
    else:
        realtime(args.seconds or 60.0, args.blocks, args.rates, args.runs, args.load)


if __name__ == "__main__":
    main()
