"""The FxLMS's error signals: one contract for everything that maps a signal's name (no
ROS, no numba: the command line reads it for --help).

Each error signal is where the rig samples it (its column in a sample row, the kernel's
layout, physics.kernel.O_*), where the bag contract records it (topic, message field),
its unit, and its label in the analysis (analysis.SIGNALS). The paper's controllers
A, B and C are three of them. A virtual one is computed from other columns by the
controller's side (`inputs`; control.error_source): the mesh-force estimate of
controller D, from both bearings' line-of-action accelerations, which the bag records.
"""

from __future__ import annotations

from dataclasses import dataclass

from gear_whine_ros.contract.topics import (
    ENCODER,
    GEAR_ANGULAR_ACCEL,
    GEAR_BEARING_IMU,
    PINION_ANGULAR_ACCEL,
    TopicSpec,
)


@dataclass(frozen=True)
class ErrorSignal:
    name: str  # the FxLMS's `error_signal`
    row: int  # its column in a sample row (physics.kernel: O_VEL + 1, ...); -1: virtual
    topic: TopicSpec | None  # where the bag contract records it (None: virtual)
    field: str | None  # the message field
    unit: str
    label: str | None  # analysis.SIGNALS' label (None: the speed is not among them)
    inputs: tuple[int, ...] = ()  # a virtual signal's columns: y_g'', y_p'' (O_ACC + 1, + 3)

    @property
    def virtual(self) -> bool:
        return self.row < 0


SIGNALS = {s.name: s for s in (
    ErrorSignal("gear_angular_acceleration", 9, GEAR_ANGULAR_ACCEL, "accel.angular.z",
                "rad/s^2", "theta_g_ddot"),
    ErrorSignal("gear_angular_velocity", 5, ENCODER, "velocity", "rad/s", None),
    ErrorSignal("gear_bearing_loa", 13, GEAR_BEARING_IMU, "linear_acceleration.y", "m/s^2",
                "y_g_ddot"),
    ErrorSignal("pinion_angular_acceleration", 10, PINION_ANGULAR_ACCEL, "accel.angular.z",
                "rad/s^2", "theta_p_ddot"),
    ErrorSignal("mesh_force_estimate", -1, None, None, "N", "F_N_hat", inputs=(13, 15)),
)}
NAMES = tuple(SIGNALS)
# The paper's controllers. A: its text names theta_g-dot, its figures show the angular
# acceleration; A uses the acceleration (gear_angular_velocity remains a choice).
CONTROLLERS = {
    "A": "gear_angular_acceleration",
    "B": "gear_bearing_loa",
    "C": "pinion_angular_acceleration",
    "D": "mesh_force_estimate",  # beyond the paper: its future scope, virtual sensing
}
PAPER_CONTROLLERS = ("A", "B", "C")


def own_label(controller: str) -> str:
    """The analysis label of a controller's own error signal."""
    label = SIGNALS[CONTROLLERS[controller]].label
    assert label is not None  # A, B, C and D all have one
    return label
