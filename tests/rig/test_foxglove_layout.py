"""config/foxglove_layout.json: valid, and every plotted path exists on a rig topic."""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from gear_whine_ros.bag.cdr_template import TYPESTORE, topic_template
from gear_whine_ros.contract.topics import (
    DIAGNOSTICS,
    FXLMS_WEIGHTS,
    LIVE_TOPICS,
    MESH,
    MESH_FIELDS,
    TOPICS_BY_NAME,
)
from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove_layout.json"
# The weights' columns at the default orders (what fxlms_node labels /fxlms/weights with).
WEIGHT_FIELDS = FxlmsController.weight_fields(SimpleNamespace(config=FxlmsConfig()))
COLUMNS = {MESH.name: MESH_FIELDS, FXLMS_WEIGHTS.name: WEIGHT_FIELDS}
_STEP = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")  # field, or field[index]


def _layout() -> dict:
    return json.loads(LAYOUT.read_text(encoding="utf-8"))


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column")
    return _leaves(node["first"]) + _leaves(node["second"])


def _series() -> list[tuple[str, dict]]:
    return [(panel, path) for panel, config in _layout()["configById"].items()
            for path in config.get("paths", [])]


def _split(value: str) -> tuple[str, str]:
    """'/rig/mesh.data[3]' -> ('/rig/mesh', 'data[3]'): the longest rig topic it starts with."""
    topics = [t for t in TOPICS_BY_NAME if value.startswith(t + ".")]
    assert topics, f"{value!r} is on no rig topic"
    topic = max(topics, key=len)
    return topic, value[len(topic) + 1:]


def _template_message(topic: str):
    """A message of the topic as the rig serializes it (labelled arrays at full width)."""
    spec = TOPICS_BY_NAME[topic]
    data = topic_template(spec, COLUMNS.get(topic, ())).data
    return TYPESTORE.deserialize_cdr(data, spec.msgtype)


def test_layout_is_a_foxglove_layout_whose_tree_holds_exactly_its_panels() -> None:
    layout = _layout()
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes"}
    leaves = _leaves(layout["layout"])
    assert sorted(leaves) == sorted(layout["configById"])
    assert all(panel.startswith(("Plot!", "DiagnosticSummary!")) for panel in leaves)
    assert all(config["foxglovePanelTitle"] for config in layout["configById"].values())


def test_layout_shows_the_nodes_health_from_the_diagnostics_topic() -> None:
    panels = {k: v for k, v in _layout()["configById"].items()
              if k.startswith("DiagnosticSummary!")}
    assert [p["topicToRender"] for p in panels.values()] == [DIAGNOSTICS.name]
    assert DIAGNOSTICS in LIVE_TOPICS  # the live view forwards it


def test_layout_plots_the_key_quantities() -> None:
    values = {path["value"] for _, path in _series()}
    topics = {_split(v)[0] for v in values}
    assert topics >= {"/rig/gear_bearing/imu", "/rig/pinion_bearing/imu",
                      "/rig/gear/angular_acceleration", "/rig/pinion/angular_acceleration",
                      "/rig/mesh", "/drive/torque_ripple", "/fxlms/weights"}
    for field in ("transmission_error", "mesh_stiffness", "normal_force"):
        assert f"/rig/mesh.data[{MESH_FIELDS.index(field)}]" in values, field
    assert {f"/fxlms/weights.data[{i}]" for i in range(len(WEIGHT_FIELDS))} <= values


@pytest.mark.parametrize(("panel", "path"), _series(), ids=lambda x: x if isinstance(x, str)
                         else x["value"])
def test_every_series_is_a_field_of_a_rig_topic_within_its_columns(panel: str,
                                                                   path: dict) -> None:
    topic, field_path = _split(path["value"])
    value = _template_message(topic)
    for step in field_path.split("."):
        match = _STEP.match(step)
        assert match, f"{panel}: {path['value']}: cannot read {step!r}"
        name, index = match.groups()
        assert hasattr(value, name), f"{panel}: {path['value']}: no field {name!r}"
        value = getattr(value, name)
        if index is not None:
            assert int(index) < len(value), f"{panel}: {path['value']}: index out of range"
            value = value[int(index)]
    assert isinstance(value, float), f"{panel}: {path['value']} is not a number"
    if topic in COLUMNS:  # a labelled column: the label names the field at that index
        index = int(re.fullmatch(r"data\[(\d+)\]", field_path).group(1))
        assert COLUMNS[topic][index] in path["label"], (path["label"], COLUMNS[topic][index])
    # header.stamp only where there is a header; the others plot on the receive time.
    stamped = TOPICS_BY_NAME[topic].frame_id is not None
    assert path["timestampMethod"] == ("headerStamp" if stamped else "receiveTime")
    assert path["enabled"] is True
