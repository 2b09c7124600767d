"""What the CAN path costs against the ideal motor: attenuation of the error
signal with controller B, over python-can's virtual bus to the emulated ODrive.

  python bench/can_drive.py [--seconds 2.5]

Rows: the ideal motor (u = y); ODrive CANSimple (float32 torque) at frame rates of
10, 5, 2.5 and 1 kHz (the drive holds each frame); an integer torque setpoint as
CiA 402's target torque 0x6071 (INT16 per mille of rated torque) for rated torques of
50, 100 and 200 N m (the rig's steady torque is 29 N m), at 10 kHz frames; and the
CiA 402 sink itself (canopen's 402 profile to the emulated drive), rated 100 N m.
Attenuation of y_g'' at orders 1-3, the last 0.5 s against 0.2-0.5 s (before the
controller switches on at 0.5 s).
"""

from __future__ import annotations

import argparse
import time

from gear_whine_ros.studies.can_loop import run_can_loop

ROWS = (
    ("ideal motor", dict(sink=None)),
    ("ODrive, 10 kHz frames", dict(sink="odrive", frame_every=1)),
    ("ODrive, 5 kHz frames", dict(sink="odrive", frame_every=2)),
    ("ODrive, 2.5 kHz frames", dict(sink="odrive", frame_every=4)),
    ("ODrive, 1 kHz frames", dict(sink="odrive", frame_every=10)),
    ("INT16 per mille of 50 N m", dict(sink="odrive", quantum=0.05)),
    ("INT16 per mille of 100 N m", dict(sink="odrive", quantum=0.1)),
    ("INT16 per mille of 200 N m", dict(sink="odrive", quantum=0.2)),
    ("CiA 402 sink, rated 100 N m", dict(sink="cia402", rated_torque=100.0)),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.5)
    args = parser.parse_args()
    run_can_loop(0.01)  # compile outside the timing
    end = args.seconds
    print(f"{'drive path':30s} {'order 1':>8s} {'order 2':>8s} {'order 3':>8s}  "
          f"{'frames':>7s}  wall")
    ideal = None
    for label, options in ROWS:
        start = time.perf_counter()
        r = run_can_loop(args.seconds, **options)
        db = r.attenuation_db((0.2, 0.5), (end - 0.5, end))
        ideal = db if ideal is None else ideal
        cost = " ".join(f"{d - i:+.1f}" for d, i in zip(db, ideal, strict=True))
        print(f"{label:30s} {db[0]:7.1f}  {db[1]:7.1f}  {db[2]:7.1f}   {r.frames:7d}  "
              f"{time.perf_counter() - start:4.1f} s   (vs ideal: {cost} dB)")


if __name__ == "__main__":
    main()
