"""Benchmarks of the node graph (separate processes, as gear-whine rig starts them).

  python bench/graph.py lockstep [--seconds 5] [--blocks 1 5 10 20]
  python bench/graph.py realtime [--seconds 60] [--blocks 1 5 10 20] [--rates ...]

Controller B, with the recorder. For each block size (blocks transport) and for samples
transport: lock-step, the real-time factor at 10 kHz, the nodes as separate processes
and composed (rig_container); real time, the highest sensor rate held for the whole run
(< 0.1 % late blocks, no sample missing in the bag), trying the rates from the highest
down (those of at most MAX_BLOCK_RATE blocks per second). CPU per process [s] over the
run, start-up included. Targets: 10 kHz held with the
default block (moonshot 20 kHz); lock-step >= 1x (moonshot 3x); samples transport
lock-step >= 0.3x.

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

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.core.errors import GearWhineError
from gear_whine_ros.graph.rig_launcher import RigRun, run_rig
from gear_whine_ros.studies.rig_report import completeness

DOMAINS = iter(range(190, 233))  # a fresh ROS domain per run: a graph that just ended
#                                  stays in its domain's discovery for a while
RATES = (20_000.0, 15_000.0, 10_000.0, 5_000.0, 2_000.0, 1_000.0)
HELD = 1e-3  # late blocks at most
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


def realtime(seconds: float, blocks: list[int], rates: list[float]) -> None:
    for label, transport, size in _setups(blocks):
        best = None
        for rate in sorted((r for r in rates if r / (size or 1) <= MAX_BLOCK_RATE),
                           reverse=True):
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    run = run_rig("B", seconds, Path(tmp) / "run", mode="realtime", rate=rate,
                                  domain_id=next(DOMAINS), echo=False, transport=transport,
                                  block_size=size)
                except GearWhineError as exc:  # a speed loop too slow, a run far behind
                    print(f"realtime {rate:6.0f} Hz, {label}: NOT held ({exc})", flush=True)
                    continue
                ticks, _, missing = completeness(run, read_rig_bag(run.bag))
            t = run.summary["timing"]
            held = t["miss_fraction"] < HELD and not missing
            lost = sum(missing.values()) if missing else 0
            print(f"realtime {rate:6.0f} Hz, {label}, {seconds:g} s: "
                  f"{t['deadline_misses']:.0f}/{t['blocks']:.0f} blocks late "
                  f"({100 * t['miss_fraction']:.3f} %), {lost} samples lost of {ticks}, "
                  f"jitter p99 {t['jitter_p99_us']:.0f} us, block work p50/p99 "
                  f"{t['block_work_p50_us']:.0f}/{t['block_work_p99_us']:.0f} us, command age "
                  f"p50/p99 {t['command_age_p50_blocks']:.1f}/{t['command_age_p99_blocks']:.1f}"
                  f" blocks ({t['late_commands']:.0f} late), latency p50/p99 "
                  f"{t['latency_p50_us']:.0f}/{t['latency_p99_us']:.0f} us; CPU [s] "
                  f"{_cpu(run)}  {'held' if held else 'NOT held'}", flush=True)
            if held:
                best = rate
                break
        print(f"highest rate held, {label}: {f'{best:g} Hz' if best else 'none'}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("lockstep", "realtime"))
    parser.add_argument("--seconds", type=float)
    parser.add_argument("--blocks", type=int, nargs="+", default=[1, 5, 10, 20])
    parser.add_argument("--rates", type=float, nargs="+", default=list(RATES))
    args = parser.parse_args()
    print(_ros_wheels(), flush=True)
    if args.what == "lockstep":
        lockstep(args.seconds or 5.0, args.blocks)
    else:
        realtime(args.seconds or 60.0, args.blocks, args.rates)


if __name__ == "__main__":
    main()
