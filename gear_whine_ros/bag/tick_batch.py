"""A batch of consecutive rig ticks (SI units, stamps in ns) as the bag writer takes
it, checked on the way in, and which of its columns goes into which message field."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_whine_ros.bag.cdr_template import NS_PER_S
from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    ENCODER,
    GEAR_ANGULAR_ACCEL,
    GEAR_BEARING_IMU,
    JOINT_NAMES,
    MESH,
    PINION_ANGULAR_ACCEL,
    PINION_BEARING_IMU,
    STEADY_TORQUE,
    TORQUE_RIPPLE,
)

MAX_TIME_NS = (2**31 - 1) * NS_PER_S  # header.stamp.sec is int32


def _float_array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"TickBatch.{name}: need real numbers, got dtype {arr.dtype}")
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    ):
        raise ValueError(f"TickBatch.{name}: need shape {want}, got {arr.shape}")
    return arr.astype(np.float64, copy=False)


def _time_array(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iu":
        raise ValueError(f"TickBatch.{name}: need integer nanoseconds, got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ValueError(f"TickBatch.{name}: need shape (N,), got {arr.shape}")
    if arr.size and (arr.min() < 0 or arr.max() > MAX_TIME_NS):
        raise ValueError(f"TickBatch.{name}: times must lie in [0, {MAX_TIME_NS}] ns")
    arr = arr.astype(np.int64, copy=False)
    if np.any(np.diff(arr) < 0):
        raise ValueError(f"TickBatch.{name}: times must not decrease")
    return arr


@dataclass
class TickBatch:
    """N consecutive sensor ticks of the rig (SI units), plus optional FxLMS weights.

    Attributes
    ----------
    time_ns : (N,) int64
        Simulation time [ns]; written as header.stamp and as MCAP log and publish time.
    position, velocity : (N, 4) float64
        Shaft angles [rad] and speeds [rad/s] in `JOINT_NAMES` order.
    gear_bearing_accel, pinion_bearing_accel : (N, 2) float64
        Bearing-block accelerations [m/s^2]: column 0 = PLOA (x), column 1 = LOA (y).
    gear_angular_accel, pinion_angular_accel : (N,) float64
        Angular accelerations [rad/s^2].
    steady_torque, torque_ripple, drive_torque : (N,) float64
        T_s, y and the applied M_d [N m].
    mesh : (N, F) float64
        Mesh ground truth, columns in the writer's `mesh_fields` order.
    weights : (M, K) float64 or None
        FxLMS weights, columns in the writer's `weight_fields` order.
    weights_time_ns : (M,) int64 or None
        Times of the weight rows [ns], within [time_ns[0], time_ns[-1]].
    """

    time_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    gear_bearing_accel: np.ndarray
    pinion_bearing_accel: np.ndarray
    gear_angular_accel: np.ndarray
    pinion_angular_accel: np.ndarray
    steady_torque: np.ndarray
    torque_ripple: np.ndarray
    drive_torque: np.ndarray
    mesh: np.ndarray
    weights: np.ndarray | None = None
    weights_time_ns: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.time_ns = _time_array("time_ns", self.time_ns)
        n = len(self.time_ns)
        joints = len(JOINT_NAMES)
        for name, shape in (
            ("position", (n, joints)),
            ("velocity", (n, joints)),
            ("gear_bearing_accel", (n, 2)),
            ("pinion_bearing_accel", (n, 2)),
            ("gear_angular_accel", (n,)),
            ("pinion_angular_accel", (n,)),
            ("steady_torque", (n,)),
            ("torque_ripple", (n,)),
            ("drive_torque", (n,)),
            ("mesh", (n, None)),
        ):
            setattr(self, name, _float_array(name, getattr(self, name), shape))
        if (self.weights is None) != (self.weights_time_ns is None):
            raise ValueError("TickBatch: give weights and weights_time_ns together, or neither")
        if self.weights is not None:
            self.weights_time_ns = _time_array("weights_time_ns", self.weights_time_ns)
            m = len(self.weights_time_ns)
            self.weights = _float_array("weights", self.weights, (m, None))
            outside = m and (
                n == 0
                or self.weights_time_ns[0] < self.time_ns[0]
                or self.weights_time_ns[-1] > self.time_ns[-1]
            )
            if outside:
                raise ValueError(
                    "TickBatch.weights_time_ns: weights must lie within the batch's ticks "
                    "[time_ns[0], time_ns[-1]]"
                )

    def __len__(self) -> int:
        return len(self.time_ns)


def tick_values(b: TickBatch) -> dict[str, dict[str, np.ndarray]]:
    """Which TickBatch column goes into which message field, per topic."""
    return {
        ENCODER.name: {"position": b.position, "velocity": b.velocity},
        GEAR_BEARING_IMU.name: {
            "linear_acceleration.x": b.gear_bearing_accel[:, 0],
            "linear_acceleration.y": b.gear_bearing_accel[:, 1],
        },
        PINION_BEARING_IMU.name: {
            "linear_acceleration.x": b.pinion_bearing_accel[:, 0],
            "linear_acceleration.y": b.pinion_bearing_accel[:, 1],
        },
        GEAR_ANGULAR_ACCEL.name: {"accel.angular.z": b.gear_angular_accel},
        PINION_ANGULAR_ACCEL.name: {"accel.angular.z": b.pinion_angular_accel},
        STEADY_TORQUE.name: {"wrench.torque.z": b.steady_torque},
        TORQUE_RIPPLE.name: {"wrench.torque.z": b.torque_ripple},
        DRIVE_TORQUE.name: {"wrench.torque.z": b.drive_torque},
        MESH.name: {"data": b.mesh},
    }
