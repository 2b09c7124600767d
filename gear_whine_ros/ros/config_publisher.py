"""A node's settings on its latched topic (/rig/config, /fxlms/config: contract.run_config)."""

from __future__ import annotations

from rclpy.node import Node
from std_msgs.msg import String

from gear_whine_ros.contract import run_config
from gear_whine_ros.contract.topics import TopicSpec
from gear_whine_ros.ros.runtime import qos


def publish_config(node: Node, spec: TopicSpec, settings: dict):
    """Publish the settings once, latched (a recorder that matches later still gets them);
    the publisher, which the node keeps for as long as it runs."""
    publisher = node.create_publisher(String, spec.relative, qos(spec))
    publisher.publish(String(data=run_config.encode(spec.name, settings)))
    return publisher
