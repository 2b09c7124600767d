"""A subscriber in its own process for replay tests: records what arrives, as JSON.

    python bag_listener.py OUT.json SECONDS TOPIC:TYPE [TOPIC:TYPE ...]

Subscribes raw (reliable, depth 1000) to each topic; writes, per message in arrival
order, the topic, the bytes (hex) and the arrival time [s, monotonic], after
SECONDS of quiet after the last message (or FIRST_WAIT without any message).
"""

from __future__ import annotations

import json
import os
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from gear_whine_ros.ros.messages import import_message_class

FIRST_WAIT = 30.0  # [s] longest wait for the first message


def main(out: str, quiet: float, topics: list[str]) -> int:
    rclpy.init()
    node = rclpy.create_node("bag_listener")
    got: list[tuple[str, str, float]] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    for spec in topics:
        name, msgtype = spec.split(":")

        def on_message(data: bytes, name: str = name) -> None:
            got.append((name, data.hex(), time.monotonic()))

        node.create_subscription(import_message_class(msgtype), name, on_message, qos, raw=True)
    print("ready", flush=True)
    start = last = time.monotonic()
    while time.monotonic() - (last if got else start) < (quiet if got else FIRST_WAIT):
        before = len(got)
        rclpy.spin_once(node, timeout_sec=0.01)
        if len(got) != before:
            last = time.monotonic()
    with open(out, "w") as f:
        json.dump(got, f)
    # The result is written; no teardown: twice in CI a listener of /clock hung in Fast
    # DDS's teardown after this point (the nodes' own exits are bounded by run_node).
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), sys.argv[3:]))
