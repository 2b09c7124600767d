"""graph/dds_transport: a real-time graph's nodes talk over loopback UDP, not shared
memory, unless the user chose their own DDS set-up (the profile on a real Fast DDS:
tests/ros/test_loopback_udp_profile.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gear_whine_ros.graph.dds_transport import PROFILE, realtime_transport


def test_a_default_environment_gets_the_loopback_udp_profile() -> None:
    added = realtime_transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert Path(added["FASTDDS_DEFAULT_PROFILES_FILE"]).name == PROFILE
    assert Path(added["FASTDDS_DEFAULT_PROFILES_FILE"]).is_file()
    assert added["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert realtime_transport({}) == added


@pytest.mark.parametrize("env", [
    {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"},
    {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"},
    {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"},
])
def test_a_users_own_dds_set_up_is_left_alone(env: dict[str, str]) -> None:
    assert realtime_transport(env) == {}
