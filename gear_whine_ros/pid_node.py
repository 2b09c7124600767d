"""pid_node: the PID speed controller as a ROS 2 node (thin wrapper on control.pid).

Subscribes /rig/encoder, answers every encoder message with the steady torque T_s on
/drive/steady_torque, stamped with the encoder message's stamp (the tick it answers),
so the plant can match commands to ticks in lock-step and measure their age in real
time. Parameters: the rig's (operating point, for the set point and the feed-forward
start) and the PID gains, from the parameter file (`/**` and `pid_node` sections).
A malformed encoder message (wrong joints, a NaN speed) holds the last output and is
reported once; one whose stamp cannot be read is not answered (there is no tick to
answer), which the plant reports as silence.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gear_whine_ros.control.pid import PidGains, PidSpeedController
from gear_whine_ros.physics.geometry import gear_geometry
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.ros.parameters import declare
from gear_whine_ros.ros.runtime import qos, run_node
from gear_whine_ros.ros.wire import MessageReader, TickWire
from gear_whine_ros.topics import ENCODER, STEADY_TORQUE


class PidNode(Node):
    """The speed loop: encoder in, steady torque out, one answer per tick."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("pid_node", **kwargs)
        rig = declare(self, RigParameters)
        gains = declare(self, PidGains)
        g = gear_geometry(rig)
        target = 2.0 * math.pi * rig.mesh_frequency / rig.teeth_gear
        self.pid = PidSpeedController(gains, target, rig.sensor_period)
        # Compile (or load) the update now, before the node appears on the graph: a
        # first tick that waits seconds for numba would look like a silent node.
        PidSpeedController(gains, target, rig.sensor_period).update(target)
        if rig.start == "feedforward":
            self.pid.preset(rig.load_torque * g.base_radius_gear / g.base_radius_pinion, target)
        self.publisher = self.create_publisher(WrenchStamped, STEADY_TORQUE.name,
                                               qos(STEADY_TORQUE))
        self.wire = TickWire()
        self.reader = MessageReader(ENCODER, ("velocity",))
        # Serialized in, serialized out: a tick costs microseconds, not a deserialisation.
        self.create_subscription(JointState, ENCODER.name, self.on_encoder, qos(ENCODER),
                                 raw=True)
        self.bad_messages = 0

    def on_encoder(self, data: bytes) -> None:
        read = self.reader.read(data)
        if read is None:
            self._report_bad()
            return  # without a readable stamp there is no tick to answer
        stamp, velocity = read
        speed = velocity[0]  # the drive shaft's speed (paper Fig. 5)
        if not math.isfinite(speed):
            self._report_bad()
        torque = self.pid.update(speed)  # a non-finite speed holds the output
        self.publisher.publish(self.wire.torque(STEADY_TORQUE.name, stamp, torque))

    def _report_bad(self) -> None:
        self.bad_messages += 1
        if self.bad_messages == 1:
            self.get_logger().warning(
                f"{ENCODER.name}: malformed or non-finite message, holding T_s = "
                f"{self.pid.output:.4g} N m (reported once)")


def main(args: list[str] | None = None) -> int:
    return run_node(PidNode, "pid_node", args)


if __name__ == "__main__":
    sys.exit(main())
