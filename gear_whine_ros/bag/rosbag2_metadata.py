"""The rosbag2 metadata format written here: version 8, QoS profiles as a YAML string.

rosbag2 reads `metadata.yaml` (and, from Jazzy on, the same text in the MCAP file's
`rosbag2` metadata record) with yaml-cpp, field by field as the version says:

* Humble (rosbag2_storage/src/rosbag2_storage/metadata_io.cpp, branch humble) reads
  `offered_qos_profiles` with `as<std::string>()` for every version >= 4, and its
  player parses that string with the policies as numbers
  (rosbag2_transport/src/rosbag2_transport/qos.cpp). It checks no upper bound on the
  version and ignores the fields it does not know. Version 9 writes the profiles as
  a YAML list, which is not a string: Humble cannot open such a bag.
* Jazzy and Kilted (rosbag2_storage/include/rosbag2_storage/yaml.hpp, branches jazzy
  and rolling) read a list for version >= 9 and a string for 4..8, which they parse
  with the policies as numbers or names (rosbag2_storage/src/rosbag2_storage/qos.cpp);
  they require custom_data (>= 6), type_description_hash (>= 7) and ros_distro (>= 8).

Version 8, profiles as a string with numeric policies, is the one form all three read.
The MCAP channels carry the same string (`offered_qos_profiles`), which Humble's MCAP
plugin hands to its player unchanged. `tests/bag/test_bag_metadata.py` holds each
distribution's rules and checks the written files against them.
"""

from __future__ import annotations

import yaml

VERSION = 8
DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's where PyYAML has it


def qos_text(profiles: list[dict]) -> str:
    """`offered_qos_profiles` as version 8 has it: a YAML document in a string, "" if none.

    Policies given by name (version 9 and newer writers) are written as the rmw
    numbers Humble parses (rmw/types.h); numbers stay as they are.
    """
    if not profiles:
        return ""
    return yaml.dump([{key: _number(key, value) for key, value in p.items()}
                      for p in profiles], Dumper=DUMPER, default_flow_style=False,
                     sort_keys=False).strip()


def _number(key: str, value: object) -> object:
    names = _RMW_NUMBERS.get(key, {})
    return names.get(value, value) if isinstance(value, str) else value


# rmw_qos_*_policy_t values (rmw/include/rmw/types.h).
_RMW_NUMBERS = {
    "history": {"system_default": 0, "keep_last": 1, "keep_all": 2, "unknown": 3},
    "reliability": {"system_default": 0, "reliable": 1, "best_effort": 2, "unknown": 3,
                    "best_available": 4},
    "durability": {"system_default": 0, "transient_local": 1, "volatile": 2, "unknown": 3,
                   "best_available": 4},
    "liveliness": {"system_default": 0, "automatic": 1, "manual_by_node": 2,
                   "manual_by_topic": 3, "unknown": 4, "best_available": 5},
}
