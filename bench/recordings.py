"""Benchmarks of recordings: recorder throughput, analysis time.

  python bench/recordings.py recorder [--seconds 5] [--rates 1000 2000 4000 6000 8000 0]
  python bench/recordings.py analyze [--seconds 10]

recorder: recorder_node in its own process; this process publishes the rig's nine
per-tick topics (serialized messages taken from a simulated bag, so every byte is a
real rig message) at a tick rate for SECONDS, then stops the recorder with SIGINT
and counts what the bag holds. Rate 0 = as fast as this publisher can. A rate is
sustained if no message is lost; the figure is messages/s recorded.

analyze: `gear-whine analyze` (a fresh process, as a user runs it) on a SECONDS-long
10 kHz bag from the offline runner; target < 5 s for 10 s.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOMAIN = 191


def _rig_messages(tmp: Path) -> list[tuple[str, str, bytes]]:
    """One tick of every per-tick topic: (topic, type, serialized bytes)."""
    from gear_whine_ros.bag.bag_reader import read_bag
    from gear_whine_ros.offline.simulate import simulate
    from gear_whine_ros.physics.parameters import RigParameters

    simulate(RigParameters(), 0.01, out=tmp / "source", progress=False)
    bag = read_bag(tmp / "source")
    return [(name, bag.topics[name].msgtype, bag.data[bag.indices(name)[50]])
            for name in bag.topic_names]


def recorder(seconds: float, rates: list[float]) -> None:
    os.environ["ROS_DOMAIN_ID"] = str(DOMAIN)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy

    from gear_whine_ros.bag.bag_reader import read_bag
    from gear_whine_ros.contract.topics import TOPICS_BY_NAME
    from gear_whine_ros.ros.messages import import_message_class
    from gear_whine_ros.ros.runtime import qos

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        tick = _rig_messages(tmp)
        rclpy.init()
        node = rclpy.create_node("recorder_bench_publisher")
        pubs = [(node.create_publisher(import_message_class(msgtype), topic,
                                       qos(TOPICS_BY_NAME[topic])), data)
                for topic, msgtype, data in tick]
        best = 0.0
        for i, rate in enumerate(rates):
            out = tmp / f"bag{i}"
            env = {**os.environ, "PYTHONPATH": str(REPO)}
            rec = subprocess.Popen([sys.executable, "-m", "gear_whine_ros.recorder_node",
                                    "--ros-args", "-p", f"output:={out}"],
                                   env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            deadline = time.monotonic() + 30
            while not all(p.get_subscription_count() for p, _ in pubs):
                if time.monotonic() > deadline:
                    raise SystemExit("the recorder never subscribed")
                time.sleep(0.01)
            time.sleep(0.5)  # every subscription of the recorder matched
            sent, start = 0, time.monotonic()
            while (now := time.monotonic()) - start < seconds:
                due = int((now - start) * rate) if rate else sent + 1
                while sent < due:
                    for pub, data in pubs:
                        pub.publish(data)
                    sent += 1
                if rate:
                    time.sleep(0.0005)
            wall = time.monotonic() - start
            rec.send_signal(signal.SIGINT)  # the process this benchmark started
            rec.wait(timeout=60)
            recorded = len(read_bag(out).data)
            messages = sent * len(pubs)
            lost = messages - recorded
            label = f"{rate:7.0f} ticks/s" if rate else "   max ticks/s"
            print(f"recorder {label}: sent {messages} messages in {wall:.2f} s "
                  f"({messages / wall:8.0f} msg/s), recorded {recorded}, lost {lost}"
                  f"  {'sustained' if lost == 0 else 'NOT sustained'}")
            if lost == 0:
                best = max(best, recorded / wall)
        node.destroy_node()
        rclpy.shutdown()
    print(f"recorder throughput sustained without loss: {best:.0f} messages/s "
          f"({len(tick)} topics per tick; the publisher here is one Python process)")


def analyze(seconds: float) -> None:
    from gear_whine_ros.offline.simulate import simulate
    from gear_whine_ros.physics.parameters import RigParameters

    with tempfile.TemporaryDirectory() as tmp_name:
        bag = Path(tmp_name) / "bag"
        simulate(RigParameters(), seconds, out=bag, progress=False)
        size = sum(f.stat().st_size for f in bag.iterdir())
        start = time.perf_counter()
        run = subprocess.run([sys.executable, "-m", "gear_whine_ros", "analyze", str(bag)],
                             capture_output=True, text=True, check=False)
        wall = time.perf_counter() - start
        if run.returncode:
            raise SystemExit(run.stderr)
        from gear_whine_ros.studies import analysis
        t0 = time.perf_counter()
        data = analysis.load(bag)
        t1 = time.perf_counter()
        analysis.analyse(data)
        t2 = time.perf_counter()
    print(f"gear-whine analyze, {seconds:g} s at 10 kHz ({size / 2**20:.1f} MiB): {wall:.2f} s "
          f"wall (target < 5 s for 10 s) {'met' if wall < 5 or seconds != 10 else 'NOT met'}")
    print(f"  in-process: read + decode {t1 - t0:.2f} s, analysis {t2 - t1:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    r = sub.add_parser("recorder")
    r.add_argument("--seconds", type=float, default=5.0)
    r.add_argument("--rates", type=float, nargs="+", default=[1000, 2000, 4000, 6000, 8000, 0])
    a = sub.add_parser("analyze")
    a.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    if args.what == "recorder":
        recorder(args.seconds, args.rates)
    else:
        analyze(args.seconds)


if __name__ == "__main__":
    main()
