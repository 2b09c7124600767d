"""Markers and fixtures the whole suite shares.

Markers (applied here by path, or in a test file with `@pytest.mark.<name>`):

* `ros`: imports rclpy or starts ROS nodes (every test under tests/ros, and ROS_FILES);
* `graph`: starts ROS node processes (a node graph, or one node as a process), so it
  takes seconds of wall clock and discovery: GRAPH_FILES, or marked in the file;
* `slow`: a ROS-free test that runs the rig for seconds (a study, a long closed loop),
  marked in its file;
* `jazzy`: a ROS test scripts/test.sh runs on Jazzy too.

`pytest -m "not graph and not slow"` is the quick core; scripts/test.sh runs everything.

scripts/test.sh runs the whole suite on Kilted, then `pytest -m jazzy` on Jazzy: the
tests of what depends on the distribution (rclpy's nodes, executors, lifecycle and
services in process, rcl's parameter files and names, one lock-step graph and two
namespaced ones), not the wall-clock graphs again (real time, kills, CAN rates), which
would double the suite's time and its exposure to a loaded machine. `pytest -m ros` on
Jazzy runs every ROS test. A new test file that imports rclpy or starts nodes belongs
under tests/ros (or in ROS_FILES).

Fixtures: `ros_domain_id` (a ROS domain of the test's own, never reused in the session),
`node_env` (the environment of a node process on it) and `wait_until` (a bounded wait).
Module-level constants take their domains from `tests.support.ROS_DOMAINS`, the same
allocator.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from tests import support

TESTS = Path(__file__).resolve().parent
ROS_DIRS = (TESTS / "ros",)
# Outside tests/ros: colcon builds the package against the venv's ROS and runs its nodes.
ROS_FILES = (TESTS / "test_package_layout.py",)
GRAPH_FILES = (TESTS / "test_package_layout.py", *(TESTS / "ros" / name for name in (
    "test_can_graph.py", "test_foxglove_node.py", "test_foxglove_rig.py", "test_fxlms_observer.py",
    "test_graph_run.py", "test_namespaces.py", "test_observer_replay.py",
    "test_recorder_safety.py", "test_recorder_start.py", "test_replay.py",
    "test_runtime.py")))
JAZZY_FILES = tuple(TESTS / "ros" / name for name in (
    "test_block_wire.py", "test_messages.py", "test_parameters.py", "test_parameter_files.py",
    "test_runtime.py", "test_fxlms_node.py", "test_pid_node.py", "test_fxlms_observer.py",
    "test_can_drive_node.py", "test_recorder_start.py", "test_foxglove_node.py",
    "test_replay.py", "test_namespaces.py", "test_diagnostics.py", "test_loopback_udp_profile.py"))
JAZZY_TESTS = ("test_lockstep_run_ends_cleanly_with_every_message[blocks]",)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        path = item.path.resolve()
        if path in ROS_FILES or any(d in path.parents for d in ROS_DIRS):
            item.add_marker(pytest.mark.ros)
        if path in GRAPH_FILES:
            item.add_marker(pytest.mark.graph)
        if path in JAZZY_FILES or item.name in JAZZY_TESTS:
            item.add_marker(pytest.mark.jazzy)


@pytest.fixture
def ros_domain_id() -> int:
    """A ROS domain of this test's own."""
    return support.ROS_DOMAINS.new()


@pytest.fixture
def node_env(ros_domain_id: int) -> dict[str, str]:
    """The environment of a node process on the test's domain (support.node_env)."""
    return support.node_env(ros_domain_id)


@pytest.fixture
def wait_until() -> Callable[..., None]:
    """support.wait_until: poll a condition, at most a timeout, failing with a message."""
    return support.wait_until
