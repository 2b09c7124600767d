"""A node's checks (health.py) on /diagnostics as diagnostic_msgs/DiagnosticArray.

Once per DIAGNOSTICS_PERIOD of wall time, on the steady clock: health is about the
machine, and with use_sim_time a timer on the node's clock would follow /clock (in
lock-step much slower or faster than the wall). Status names follow diagnostic_updater
("plant_node: timing"); the header has the node's time (simulated with use_sim_time).
A node with its own loop calls `publish_due()` from it too, so a busy loop still
reports. The plant publishes from its loop alone, without a timer, and from another
node's participant (`publisher`: its link to the recorder, ros.record_link): its own
participant carries the sample streams, and a further writer there, read in other
processes, can hold them up once a reader's process is killed
(tests/ros/test_graph_run.py kills the FxLMS in real time).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from gear_whine_ros.contract.topics import DIAGNOSTICS
from gear_whine_ros.rig.health import Health
from gear_whine_ros.ros.runtime import qos

DIAGNOSTICS_PERIOD = 1.0  # [s] of wall time


class DiagnosticsPublisher:
    """Publishes `checks()` every DIAGNOSTICS_PERIOD (timer, or publish_due)."""

    def __init__(self, node: Node, checks: Callable[[], Sequence[Health]],
                 hardware_id: str = "", timer: bool = True,
                 publisher: Node | None = None) -> None:
        """`publisher`: the node to publish from (in `node`'s name), if not `node`."""
        self.node = node
        self.checks = checks
        self.hardware_id = hardware_id
        self.publisher = (publisher or node).create_publisher(
            DiagnosticArray, DIAGNOSTICS.relative, qos(DIAGNOSTICS))
        self.due = time.monotonic() + DIAGNOSTICS_PERIOD
        self.sent = 0
        self.timer = (node.create_timer(DIAGNOSTICS_PERIOD / 4, self.publish_due,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
                      if timer else None)

    def publish_due(self) -> None:
        """Publish if a period has passed since the last."""
        now = time.monotonic()
        if now < self.due:
            return
        self.due = max(self.due + DIAGNOSTICS_PERIOD, now)
        self.publish()

    def publish(self) -> None:
        """Publish the checks now."""
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        name = self.node.get_name()
        msg.status = [DiagnosticStatus(
            level=bytes([h.level]), name=f"{name}: {h.check}", message=h.message,
            hardware_id=self.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in h.values])
            for h in self.checks()]
        self.publisher.publish(msg)
        self.sent += 1
