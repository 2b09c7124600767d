"""graph/dds_transport on a real Fast DDS (Kilted's and Jazzy's): two rclpy processes with
a real-time graph's environment exchange messages, and neither maps a shared-memory port."""

from __future__ import annotations

import subprocess
import sys

from gear_whine_ros.graph.dds_transport import realtime_transport
from tests.support import ROS_DOMAINS, node_env

DOMAIN = ROS_DOMAINS.new()


# Prints what it received and the Fast DDS shared-memory files it has mapped.
PEER = """
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(sys.argv[1])
got = []
if sys.argv[1] == "talker":
    pub = node.create_publisher(String, "/dds_transport_probe", 10)
else:
    node.create_subscription(String, "/dds_transport_probe", lambda m: got.append(m), 10)
end = time.monotonic() + 4.0
while time.monotonic() < end:
    if sys.argv[1] == "talker":
        pub.publish(String(data="x"))
    rclpy.spin_once(node, timeout_sec=0.02)
maps = [line.split()[-1] for line in open("/proc/self/maps") if "/dev/shm/fastdds" in line]
print(len(got), len(maps))
"""


def test_two_nodes_with_the_profile_talk_without_shared_memory() -> None:
    base = node_env(DOMAIN)
    env = {**base, **realtime_transport(base)}
    talker = subprocess.Popen([sys.executable, "-c", PEER, "talker"], env=env,
                              stdout=subprocess.PIPE, text=True)
    try:
        listener = subprocess.run([sys.executable, "-c", PEER, "listener"], env=env,
                                  capture_output=True, text=True, timeout=60, check=True)
        talked, _ = talker.communicate(timeout=60)
    finally:
        if talker.poll() is None:  # the listener failed: end the talker we started
            talker.kill()
            talker.wait(timeout=10)
    received, mapped = map(int, listener.stdout.split())
    assert received > 10, listener.stderr
    assert mapped == 0 and talked.split()[1] == "0"  # no shared-memory transport
