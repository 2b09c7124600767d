"""Raw subscriptions whose messages the node's own loop takes: no callback per message.

They live on a second node that no executor spins; the loop calls `take` for what has
arrived. Delivered one callback each, a message costs ~35 us of executor overhead here
(platform notes), more than the recorder's whole work on it.
"""

from __future__ import annotations

from collections.abc import Mapping

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile


class Taps:
    """One raw subscription per topic: {topic: (message class, QoS)}, on `name`."""

    def __init__(self, node: Node, name: str, topics: Mapping[str, tuple[type, QoSProfile]]):
        self.node = rclpy.create_node(name, context=node.context, use_global_arguments=False,
                                      start_parameter_services=False)
        self.subscriptions = {
            topic: self.node.create_subscription(cls, topic, _never_called, profile, raw=True)
            for topic, (cls, profile) in topics.items()}

    def take(self, topic: str) -> tuple[bytes, dict] | None:
        """The oldest message not yet taken: (serialized bytes, message info), or None."""
        sub = self.subscriptions[topic]
        return sub.handle.take_message(sub.msg_type, True)

    def destroy(self) -> None:
        self.node.destroy_node()


def _never_called(_: bytes) -> None:  # the taps' node is never spun
    raise AssertionError("tapped messages are taken, not delivered")
