"""Markers by path: `ros` for the tests that import rclpy or start ROS nodes and graphs,
`jazzy` for those of them that also run on ROS 2 Jazzy in scripts/test.sh.

scripts/test.sh runs the whole suite on Kilted, then `pytest -m jazzy` on Jazzy: the
tests of what depends on the distribution (rclpy's nodes, executors, lifecycle and
services in process, rcl's parameter files and names, one lock-step graph and two
namespaced ones), not the wall-clock graphs again (real time, kills, CAN rates), which
would double the suite's time and its exposure to a loaded machine. `pytest -m ros` on
Jazzy runs every ROS test. A new test file that imports rclpy or starts nodes belongs
under tests/ros (or in ROS_FILES).
"""

from __future__ import annotations

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROS_DIRS = (TESTS / "ros",)
# Outside tests/ros: colcon builds the package against the venv's ROS and runs its nodes.
ROS_FILES = (TESTS / "test_package_layout.py",)
JAZZY_FILES = tuple(TESTS / "ros" / name for name in (
    "test_block_wire.py", "test_messages.py", "test_parameters.py", "test_parameter_files.py",
    "test_runtime.py", "test_fxlms_node.py", "test_pid_node.py", "test_fxlms_observer.py",
    "test_can_drive_node.py", "test_recorder_start.py", "test_foxglove_node.py",
    "test_replay.py", "test_namespaces.py"))
JAZZY_TESTS = ("test_lockstep_run_ends_cleanly_with_every_message[blocks]",)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        path = item.path.resolve()
        if path in ROS_FILES or any(d in path.parents for d in ROS_DIRS):
            item.add_marker(pytest.mark.ros)
        if path in JAZZY_FILES or item.name in JAZZY_TESTS:
            item.add_marker(pytest.mark.jazzy)
