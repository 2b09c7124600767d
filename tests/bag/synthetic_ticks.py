"""Synthetic rig ticks for the bag tests: one TickBatch from a value per field."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gear_whine_ros.bag.tick_batch import TickBatch
from gear_whine_ros.contract.topics import MESH_FIELDS


def tick_batch(col: Callable[[int], np.ndarray], time_ns: np.ndarray,
               weights: np.ndarray | None = None,
               weights_time_ns: np.ndarray | None = None) -> TickBatch:
    """Ticks whose fields are col(k): positions 0-3, velocities 4-7, the bearings'
    accelerations 8-9 and 10-11, the angular accelerations 12 and 13, the torques 14-16
    (T_s, ripple, M_d), the mesh fields from 20 on."""
    return TickBatch(
        time_ns=time_ns, position=np.column_stack([col(k) for k in range(4)]),
        velocity=np.column_stack([col(k) for k in range(4, 8)]),
        gear_bearing_accel=np.column_stack([col(8), col(9)]),
        pinion_bearing_accel=np.column_stack([col(10), col(11)]),
        gear_angular_accel=col(12), pinion_angular_accel=col(13), steady_torque=col(14),
        torque_ripple=col(15), drive_torque=col(16),
        mesh=np.column_stack([col(20 + k) for k in range(len(MESH_FIELDS))]),
        weights=weights, weights_time_ns=weights_time_ns)
