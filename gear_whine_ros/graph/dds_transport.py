"""The DDS transport of a real-time graph: Fast DDS over loopback UDP, no shared memory.

With the shared-memory transport (what rmw_fastrtps configures for the rig's default
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) a participant's user data stopped now and then
for about 0.3 s while another participant joined the domain (the graph's own at start,
a viewer or `ros2 topic echo` later): the controllers heard no sensor block, the plant
no command, and the ripple faded. Over loopback UDP it did not happen (docs/graph.md,
"The DDS transport of a real-time graph": the counts). config/fastdds_loopback_udp.xml
is that transport, loopback only as LOCALHOST is; rmw_fastrtps takes a profile's
transports only with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT.

Lock-step graphs keep the default: they wait for every answer, a pause costs them time,
not a deadline. A user's own Fast DDS profile file, another RMW, or another discovery
range than loopback is left as it is.
"""

from __future__ import annotations

from collections.abc import Mapping

from gear_whine_ros.core.resources import config_dir

PROFILE = "fastdds_loopback_udp.xml"
PROFILE_VARIABLES = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")
FAST_DDS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
LOOPBACK_RANGES = ("", "LOCALHOST")


def realtime_transport(env: Mapping[str, str]) -> dict[str, str]:
    """The variables a real-time graph's nodes get on top of `env` (the module doc):
    none where `env` already chooses a Fast DDS profile, another RMW or a wider range."""
    if (env.get("RMW_IMPLEMENTATION", "") not in FAST_DDS
            or any(env.get(name) for name in PROFILE_VARIABLES)
            or env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") not in LOOPBACK_RANGES):
        return {}
    return {"FASTDDS_DEFAULT_PROFILES_FILE": str(config_dir() / PROFILE),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}
