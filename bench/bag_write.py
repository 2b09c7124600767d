"""Benchmark: messages per second written by RigBagWriter (and read back by read_rig_bag).

Run:  .venv/bin/python bench/bag_write.py [--seconds 1] [--rate 10000] [--weights-every 10]
(the package installed editable by scripts/venv.sh, or with PYTHONPATH=. from the repo root)

Writes a synthetic rig recording (9 topics per tick plus FxLMS weights) into a
temporary directory and prints figures; it asserts nothing (benchmarks print).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag import RigBagWriter
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.bag.tick_batch import TickBatch
from gear_whine_ros.contract.topics import MESH_FIELDS

WEIGHT_FIELDS = tuple(f"w{k}" for k in range(6))


def synthetic_batch(seconds: float, rate_hz: float, weights_every: int) -> TickBatch:
    """Smooth signals (they compress like simulator output does, unlike noise)."""
    n = round(seconds * rate_hz)
    t = np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    phase = 2 * np.pi * 200.0 * t[:, None] * 1e-9 + np.arange(40)[None, :]
    x = np.sin(phase) + 1e-3 * np.random.default_rng(0).normal(size=phase.shape)
    nf = len(MESH_FIELDS)
    w_idx = np.arange(0, n, weights_every)
    return TickBatch(
        time_ns=t,
        position=x[:, 0:4],
        velocity=x[:, 4:8],
        gear_bearing_accel=x[:, 8:10],
        pinion_bearing_accel=x[:, 10:12],
        gear_angular_accel=x[:, 12],
        pinion_angular_accel=x[:, 13],
        steady_torque=x[:, 14],
        torque_ripple=x[:, 15],
        drive_torque=x[:, 16],
        mesh=x[:, 17 : 17 + nf],
        weights=x[w_idx, 30 : 30 + len(WEIGHT_FIELDS)],
        weights_time_ns=t[w_idx],
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated time [s]")
    parser.add_argument("--rate", type=float, default=10_000.0, help="tick rate [Hz]")
    parser.add_argument("--weights-every", type=int, default=10, help="ticks per weights msg")
    parser.add_argument("--repeat", type=int, default=3, help="runs; the best is reported")
    args = parser.parse_args()

    batch = synthetic_batch(args.seconds, args.rate, args.weights_every)
    best_write = best_total = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(args.repeat):
            path = Path(tmp) / f"run{run}"
            t0 = time.perf_counter()
            writer = RigBagWriter(path, weight_fields=WEIGHT_FIELDS)
            t1 = time.perf_counter()
            writer.write(batch)
            t2 = time.perf_counter()
            writer.close()
            t3 = time.perf_counter()
            best_write, best_total = min(best_write, t2 - t1), min(best_total, t3 - t0)
            messages = sum(writer.counts.values())
        size = (path / f"{path.name}.mcap").stat().st_size
        t0 = time.perf_counter()
        read_rig_bag(path)
        read_s = time.perf_counter() - t0

    raw = len(batch) * 9  # messages per tick, before weights
    print(f"ticks: {len(batch)} ({args.seconds:g} s at {args.rate:g} Hz), messages: {messages}")
    print(f"write() only:            {messages / best_write:12,.0f} msg/s  ({best_write:.3f} s)")
    print(f"open + write + close:    {messages / best_total:12,.0f} msg/s  ({best_total:.3f} s)")
    print(f"mcap size: {size / 1e6:.2f} MB ({size / messages:.0f} B/msg, {raw} tick msgs)")
    print(f"read_rig_bag:            {messages / read_s:12,.0f} msg/s  ({read_s:.3f} s)")


if __name__ == "__main__":
    main()
