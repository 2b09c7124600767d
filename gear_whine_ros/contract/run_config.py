"""The settings a recording holds: the rig's and the FxLMS's, one JSON text each (no ROS).

A run records them twice, so that every reader finds them:

* as a latched message (std_msgs/msg/String, reliable, keep_last 1, transient_local)
  on /rig/config and /fxlms/config, which the plant and the FxLMS node publish at start
  and a recorder joining later still receives;
* in the rosbag2 metadata's custom_data, under CUSTOM_DATA's keys (metadata.yaml, and
  the same text in the MCAP file's rosbag2 record).

The analysis reads the messages (a repaired bag keeps them; its metadata is rewritten).
The keys, their units and meanings are RIG_KEYS and FXLMS_KEYS (rendered into the bag
contract in docs/recordings.md). A text that is not a JSON object with the required
keys of the right kinds is an InputFileError naming the key.
"""

from __future__ import annotations

import json
import math

from gear_whine_ros.contract.topics import TOPICS_BY_NAME, TopicQos, TopicSpec
from gear_whine_ros.core.errors import InputFileError

# Latched: one message, kept for a subscriber that matches later (a recorder started
# after the node, ros2 bag record joining a running graph).
LATCHED_QOS = TopicQos(reliability="reliable", history="keep_last", depth=1,
                       durability="transient_local")
RIG_CONFIG = TopicSpec(
    "/rig/config",
    "std_msgs/msg/String",
    None,
    "data = the rig's settings as a JSON object (tooth counts, sensor rate, profiles, "
    "bearings; docs/recordings.md), once at start",
    qos=LATCHED_QOS,
    per_tick=False,
)
FXLMS_CONFIG = TopicSpec(
    "/fxlms/config",
    "std_msgs/msg/String",
    None,
    "data = the FxLMS's settings as a JSON object (error signal, orders, step size, "
    "table, weight map, block size; docs/recordings.md), once at start",
    qos=LATCHED_QOS,
    per_tick=False,
)
CONFIG_TOPICS: tuple[TopicSpec, ...] = (RIG_CONFIG, FXLMS_CONFIG)
# Every topic of a recording's data, the settings' with the per-sample ones.
RECORDED_BY_NAME: dict[str, TopicSpec] = TOPICS_BY_NAME | {t.name: t for t in CONFIG_TOPICS}
CUSTOM_DATA = {RIG_CONFIG.name: "gear_whine_ros.rig_config",
               FXLMS_CONFIG.name: "gear_whine_ros.fxlms_config"}

# key: (kind, unit, meaning). Kinds: int, float, str, list of int, or a JSON value.
RIG_KEYS: dict[str, tuple[str, str, str]] = {
    "teeth_gear": ("int > 0", "-", "teeth of the driving gear z_g"),
    "teeth_pinion": ("int > 0", "-", "teeth of the driven pinion z_p"),
    "sensor_rate": ("float > 0", "Hz", "sensor and control rate"),
    "mesh_frequency": ("float", "Hz", "the mesh frequency set point at the start"),
    "load_torque": ("float", "N m", "the load torque at the start"),
    "speed_profile": ("str", "-", "the speed profile as written ('' constant)"),
    "load_profile": ("str", "-", "the load profile as written ('' constant)"),
    "mass_gear": ("float > 0", "kg", "m_g: the mesh-force estimate's bearing model"),
    "mass_pinion": ("float > 0", "kg", "m_p"),
    "bearing_stiffness_y": ("float > 0", "N/m", "k_y, along the line of action"),
    "bearing_damping_y": ("float >= 0", "N s/m", "c_y, along the line of action"),
}
FXLMS_KEYS: dict[str, tuple[str, str, str]] = {
    "error_signal": ("str", "-", "the error signal (contract/error_signals.py)"),
    "harmonics": ("ints", "-", "the mesh orders controlled"),
    "step_size": ("float > 0", "1/s", "kappa: per-order time constant 2 / kappa"),
    "leakage": ("float >= 0", "1/s", "lambda, the weights' leakage"),
    "output_limit": ("float > 0", "N m", "the torque ripple's limit"),
    "divergence_factor": ("float > 0", "-", "unlimited output beyond this times the "
                                            "limit: frozen"),
    "ramp_time": ("float > 0", "s", "the fade after a freeze"),
    "highpass_hz": ("float > 0", "Hz", "DC removal of a velocity error"),
    "speed_filter_hz": ("float > 0", "Hz", "the low-pass of the speed the table is read at"),
    "map_settle": ("float >= 0", "s", "the step size's soft start with a weight map"),
    "path_gain_error": ("float > 0", "-", "the model's |S| against the table's"),
    "path_phase_error": ("float", "deg", "the model's phase against the table's"),
    "secondary_path": ("str", "-", "the secondary-path table's file name"),
    "transport": ("str", "-", "blocks or samples (transport.py)"),
    "block_size": ("int > 0", "-", "samples per control block (1 with samples)"),
    "control_start": ("float >= 0", "s", "when the controller switches on"),
    "teeth_gear": ("int > 0", "-", "z_g of the reference's mesh phase z_g theta_g"),
    "teeth_pinion": ("int > 0", "-", "z_p"),
    "weight_map": ("json", "-", "the weight map read (control/weight_map.py: its "
                                "columns and rows), null without one"),
}
KEYS = {RIG_CONFIG.name: RIG_KEYS, FXLMS_CONFIG.name: FXLMS_KEYS}


def encode(topic: str, settings: dict) -> str:
    """The settings of /rig/config or /fxlms/config as their JSON text (checked)."""
    return json.dumps(check(topic, settings, "settings"), sort_keys=True)


def decode(topic: str, text: str, source: str) -> dict:
    """The settings in a recorded text; InputFileError if it is not what `encode` writes."""
    try:
        settings = json.loads(text)
    except (TypeError, ValueError) as exc:
        raise InputFileError(f"{source}: {topic} is not JSON ({exc})") from None
    return check(topic, settings, source)


def recorded(data: dict, topic: str, source: str) -> dict | None:
    """The settings of a topic in a bag read by bag.rig_bag_reader (its last message),
    None if the bag has none."""
    texts = data.get(topic, {}).get("texts")
    return decode(topic, texts[-1], source) if texts else None


def check(topic: str, settings: object, source: str) -> dict:
    """`settings` with every key of the topic present and of its kind."""
    if not isinstance(settings, dict):
        raise InputFileError(f"{source}: {topic} is not a JSON object")
    for key, (kind, unit, _) in KEYS[topic].items():
        if key not in settings:
            raise InputFileError(f"{source}: {topic} has no {key!r}")
        if not _of_kind(settings[key], kind):
            raise InputFileError(f"{source}: {topic} {key!r} = {settings[key]!r} is not "
                                 f"{_KIND_NAMES[kind]}" + (f" [{unit}]" if unit != "-" else ""))
    return settings


_KIND_NAMES = {"int": "an integer", "float": "a finite number", "str": "a string",
               "ints": "a list of integers", "json": "a JSON value",
               "int > 0": "an integer > 0", "float > 0": "a finite number > 0",
               "float >= 0": "a finite number >= 0"}


def _of_kind(value: object, kind: str) -> bool:
    base, _, bound = kind.partition(" ")  # "float >= 0": the kind, then its bound
    number = isinstance(value, int | float) and not isinstance(value, bool)
    checks = {
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": number and math.isfinite(value),
        "str": isinstance(value, str),
        "ints": isinstance(value, list) and all(_of_kind(v, "int") for v in value),
        "json": True,
    }
    if not checks[base]:
        return False
    return {"": True, "> 0": number and value > 0, ">= 0": number and value >= 0}[bound]


def rig_settings(params: object) -> dict:
    """/rig/config of a run of these rig parameters (physics.parameters.RigParameters)."""
    return {"teeth_gear": int(params.teeth_gear), "teeth_pinion": int(params.teeth_pinion),
            "sensor_rate": float(params.sensor_rate),
            "mesh_frequency": float(params.mesh_frequency),
            "load_torque": float(params.load_torque),
            "speed_profile": str(params.speed_profile),
            "load_profile": str(params.load_profile),
            "mass_gear": float(params.mass_gear), "mass_pinion": float(params.mass_pinion),
            "bearing_stiffness_y": float(params.bearing_stiffness_y),
            "bearing_damping_y": float(params.bearing_damping_y)}


def fxlms_settings(config: object, secondary_path: str, transport: object,
                   control_start: float, teeth_gear: int, teeth_pinion: int,
                   weight_map: object = None) -> dict:
    """/fxlms/config of an FxLMS (control.fxlms.FxlmsConfig: every field) and its setup
    (transport: rig.transport.Transport); weight_map: the map's JSON value
    (control.weight_map.WeightMap.to_json) or None."""
    fields = {name: getattr(config, name) for name in FXLMS_KEYS if hasattr(config, name)}
    return {**fields, "harmonics": [int(h) for h in config.harmonics],
            "secondary_path": secondary_path, "transport": str(transport.transport),
            "block_size": int(transport.control_block), "control_start": float(control_start),
            "teeth_gear": int(teeth_gear), "teeth_pinion": int(teeth_pinion),
            "weight_map": weight_map}


def keys_markdown_table(topic: str) -> str:
    """The keys of a settings topic as a markdown table (docs/recordings.md)."""
    rows = ["| key | kind | unit | meaning |", "|---|---|---|---|"]
    rows += [f"| `{k}` | {kind} | {unit} | {meaning} |"
             for k, (kind, unit, meaning) in KEYS[topic].items()]
    return "\n".join(rows) + "\n"
