"""ROS 2 messages of the rig topics, built from and read into plain numbers.

The nodes send the per-tick topics as patched byte templates (ros/wire.py); this module
holds the message classes of the rig's types and builds and reads the rest (labelled
arrays, stamps, a tick's messages for the tests and tools). Its messages are field for
field those of the offline runner's bags (the tests decode both serializations and
compare every field; only CDR padding bytes, which rclpy leaves uninitialised, may
differ), so a bag recorded from the node graph and one from `gear-whine simulate` hold
the same messages.

Reading is defensive: a command with a NaN/inf torque or a malformed layout is refused
(None) so the caller can keep its last good value and warn, never propagate it.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, WrenchStamped
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, Int64, MultiArrayDimension, String

from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    ENCODER,
    GEAR_ANGULAR_ACCEL,
    GEAR_BEARING_IMU,
    JOINT_NAMES,
    MESH,
    MESH_FIELDS,
    PINION_ANGULAR_ACCEL,
    PINION_BEARING_IMU,
    STEADY_TORQUE,
    TORQUE_RIPPLE,
    TopicSpec,
    layout_label,
)
from gear_whine_ros.physics.row_fields import ROW_FIELDS, columns

_CLASSES = {f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}": cls
            for cls in (AccelStamped, WrenchStamped, Imu, JointState, Float64MultiArray, Int64,
                        DiagnosticArray, String)}


def message_class(msgtype: str) -> type:
    """The rclpy message class of a rig topic's type (``package/msg/Name``)."""
    return _CLASSES[msgtype]


def import_message_class(msgtype: str) -> type | None:
    """The rclpy class of any installed message type ``package/msg/Name``, else None."""
    package, sep, name = msgtype.partition("/msg/")
    if not sep or not package.isidentifier() or not name.isidentifier():
        return None
    try:
        cls = getattr(importlib.import_module(f"{package}.msg"), name, None)
    except ImportError:
        return None
    return cls if isinstance(cls, type) and hasattr(cls, "_TYPE_SUPPORT") else None


def stamp(time_ns: int) -> Time:
    """builtin_interfaces/Time of a simulation time [ns]."""
    sec, nanosec = divmod(int(time_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(t: Time) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def _imu(time_ns: int, frame: str, x: float, y: float) -> Imu:
    msg = Imu()
    msg.header.stamp = stamp(time_ns)
    msg.header.frame_id = frame
    msg.orientation.w = 1.0
    msg.orientation_covariance[0] = -1.0  # no orientation (REP 145)
    msg.angular_velocity_covariance[0] = -1.0  # no angular velocity
    msg.linear_acceleration.x = float(x)
    msg.linear_acceleration.y = float(y)
    return msg


def _accel(time_ns: int, frame: str, alpha: float) -> AccelStamped:
    msg = AccelStamped()
    msg.header.stamp = stamp(time_ns)
    msg.header.frame_id = frame
    msg.accel.angular.z = float(alpha)
    return msg


def labelled_array(fields: tuple[str, ...], values: np.ndarray) -> Float64MultiArray:
    """Float64MultiArray labelled like /rig/mesh: dim[0].label = the field names."""
    msg = Float64MultiArray()
    n = len(fields)
    msg.layout.dim = [MultiArrayDimension(label=layout_label(fields), size=n, stride=n)]
    msg.data = np.asarray(values, dtype=float).tolist()
    return msg


def sensor_messages(row: np.ndarray, time_ns: int) -> dict[str, object]:
    """The plant's per-tick sensor and ground-truth messages from a sample row."""
    joints = JointState()
    joints.header.stamp = stamp(time_ns)
    joints.header.frame_id = ENCODER.frame_id
    joints.name = list(JOINT_NAMES)
    joints.position, joints.velocity = (row[f.columns].tolist()
                                        for f in ROW_FIELDS[ENCODER.name])

    def values(spec: TopicSpec) -> list[float]:
        return row[columns(spec.name)].tolist()

    return {
        ENCODER.name: joints,
        GEAR_BEARING_IMU.name: _imu(time_ns, GEAR_BEARING_IMU.frame_id,
                                    *values(GEAR_BEARING_IMU)),
        PINION_BEARING_IMU.name: _imu(time_ns, PINION_BEARING_IMU.frame_id,
                                      *values(PINION_BEARING_IMU)),
        GEAR_ANGULAR_ACCEL.name: _accel(time_ns, GEAR_ANGULAR_ACCEL.frame_id,
                                        *values(GEAR_ANGULAR_ACCEL)),
        PINION_ANGULAR_ACCEL.name: _accel(time_ns, PINION_ANGULAR_ACCEL.frame_id,
                                          *values(PINION_ANGULAR_ACCEL)),
        MESH.name: labelled_array(MESH_FIELDS, np.asarray(values(MESH))),
    }


def torque(time_ns: int, value: float, topic: str = DRIVE_TORQUE.name) -> WrenchStamped:
    """A torque command or report: wrench.torque.z [N m] in the drive-shaft frame."""
    frames = {t.name: t.frame_id for t in (STEADY_TORQUE, TORQUE_RIPPLE, DRIVE_TORQUE)}
    msg = WrenchStamped()
    msg.header.stamp = stamp(time_ns)
    msg.header.frame_id = frames[topic]
    msg.wrench.torque.z = float(value)
    return msg


def read_torque(msg: WrenchStamped) -> float | None:
    """wrench.torque.z if it is a usable command (finite), else None."""
    value = msg.wrench.torque.z
    return float(value) if math.isfinite(value) else None


def read_labelled(msg: Float64MultiArray) -> dict[str, float] | None:
    """The named values of a labelled array, or None if the layout does not match."""
    if len(msg.layout.dim) != 1:
        return None
    names = tuple(n for n in msg.layout.dim[0].label.split(",") if n)
    if len(names) != len(msg.data) or msg.layout.dim[0].size != len(names):
        return None
    return dict(zip(names, (float(v) for v in msg.data), strict=True))
