"""The replay's options without a graph: `--clock` alone means 40 Hz (as ros2 bag play),
and a replayed topic's QoS follows what was recorded, its depth capped."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from gear_whine_ros.cli.main import _parser
from gear_whine_ros.replay_node import recorded_qos


def test_clock_is_off_by_default_40_hz_when_named_and_as_given_otherwise() -> None:
    parse = _parser().parse_args
    assert parse(["replay", "bag"]).clock == 0.0
    assert parse(["replay", "bag", "--clock"]).clock == 40.0
    assert parse(["replay", "bag", "--clock", "100"]).clock == 100.0


def test_a_recorded_depth_beyond_the_cap_is_capped() -> None:
    """The cap the docs give: 10 000 messages (docs/recordings.md), whatever the bag."""
    qos = recorded_qos([{"reliability": "reliable", "durability": "volatile",
                         "history": "keep_last", "depth": 10**9}])
    assert qos.depth == 10_000


def test_reliable_and_latched_only_if_every_publisher_was() -> None:
    both = recorded_qos([{"reliability": "reliable", "durability": "transient_local",
                          "depth": 1000},
                         {"reliability": "best_effort", "durability": "transient_local",
                          "depth": 5}])
    assert both.reliability == ReliabilityPolicy.BEST_EFFORT
    assert both.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert both.depth == 1000  # the deepest
    # Older rosbag2 writes the policies as numbers (1: reliable, 1: transient local).
    numbers = recorded_qos([{"reliability": 1, "durability": 1, "history": 1, "depth": 3}])
    assert numbers.reliability == ReliabilityPolicy.RELIABLE
    assert numbers.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert numbers.depth == 10  # at least 10


def test_no_recorded_profile_replays_reliable_and_volatile() -> None:
    qos = recorded_qos([])
    assert (qos.reliability, qos.durability, qos.depth) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 10)
