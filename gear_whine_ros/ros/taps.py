"""Raw subscriptions whose messages the node's own loop takes: no callback per message.

They live on a second node that no executor spins; the loop calls `take` for what has
arrived. Delivered one callback each, a message costs ~35 us of executor overhead here
(measured on a 2-core VM), more than the recorder's whole work on it.
"""

from __future__ import annotations

from collections.abc import Mapping

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from gear_whine_ros.contract.topics import TopicSpec
from gear_whine_ros.ros.messages import message_class


class Taps:
    """One raw subscription per topic: {spec: QoS}, on a node `name` in the node's
    namespace; `subscriptions` and `take` key them by the topic's contract name.

    `own_participant`: on a DDS participant of their own (a second context) rather than
    the node's. A participant's readers share its receive and event threads; a writer
    whose process was killed (SIGKILL) can hold those up, and a reliable reader withholds
    every later sample while a lost one waits for its repair: readers of a process that
    may die must not share the participant of the stream that must not stop.
    """

    def __init__(self, node: Node, name: str, topics: Mapping[TopicSpec, QoSProfile],
                 own_participant: bool = False):
        self.context = None
        context = node.context
        if own_participant:
            self.context = context = rclpy.Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        # In the node's namespace, as the node's own subscriptions would be (a global
        # topic, /diagnostics, under its absolute name).
        self.node = rclpy.create_node(name, namespace=node.get_namespace(), context=context,
                                      use_global_arguments=False,
                                      start_parameter_services=False)
        self.subscriptions = {
            spec.name: self.node.create_subscription(message_class(spec.msgtype), spec.ros_name,
                                                     _never_called, profile, raw=True)
            for spec, profile in topics.items()}

    def take(self, topic: str) -> tuple[bytes, dict] | None:
        """The oldest message not yet taken: (serialized bytes, message info), or None."""
        sub = self.subscriptions[topic]
        return sub.handle.take_message(sub.msg_type, True)

    def destroy(self) -> None:
        self.node.destroy_node()
        if self.context is not None:
            self.context.try_shutdown()


def _never_called(_: bytes) -> None:  # the taps' node is never spun
    raise AssertionError("tapped messages are taken, not delivered")
