"""The shipped parameter file loads and equals the documented defaults (so it cannot drift)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.core.config import load_parameter_file, load_parameter_files
from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.plant_options import PlantOptions
from gear_whine_ros.rig.transport import Transport

CONFIG = Path(__file__).resolve().parents[2] / "config" / "rig.yaml"


def test_rig_yaml_is_the_defaults() -> None:
    transport = {f.name for f in dataclasses.fields(Transport)}
    known = {"plant_node": {f.name for f in dataclasses.fields(RigParameters)}
             | {f.name for f in dataclasses.fields(PlantOptions)} | transport,
             "pid_node": {f.name for f in dataclasses.fields(PidGains)} | transport,
             "recorder_node": {"output"}}
    sections = load_parameter_file(CONFIG, ("plant_node", "pid_node", "recorder_node"), known)
    rig = {k: v for k, v in sections["plant_node"].items() if k in known["plant_node"]
           and k not in {f.name for f in dataclasses.fields(PlantOptions)} | transport}
    assert RigParameters.from_mapping(rig) == RigParameters()
    assert Transport.from_mapping({k: sections["plant_node"][k] for k in transport}) == \
        Transport()
    assert PlantOptions.from_mapping({k: v for k, v in sections["plant_node"].items()
                                      if k in {f.name for f in dataclasses.fields(PlantOptions)}}
                                     ) == PlantOptions()
    gains = {k: v for k, v in sections["pid_node"].items()
             if k != "use_sim_time" and k not in transport}
    assert PidGains.from_mapping(gains) == PidGains()
    assert sections["pid_node"].get("use_sim_time") is True  # every node follows /clock


def test_wildcard_section_applies_to_every_node(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                    "plant_node:\n  ros__parameters:\n    load_torque: 10.0\n")
    sections = load_parameter_file(path, ("plant_node", "pid_node"))
    assert sections == {"plant_node": {"use_sim_time": True, "load_torque": 10.0},
                        "pid_node": {"use_sim_time": True}}


def test_wildcard_keys_go_to_the_nodes_that_know_them(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    load_torque: 15.0\n    kp: 3.0\n"
                    "plant_node:\n  ros__parameters:\n    load_torque: 10.0\n")
    known = {"plant_node": {"load_torque"}, "pid_node": {"kp"}}
    sections = load_parameter_file(path, ("plant_node", "pid_node"), known)
    assert sections == {"plant_node": {"load_torque": 10.0}, "pid_node": {"kp": 3.0}}
    path.write_text("/**:\n  ros__parameters:\n    nobody_has_this: 1\n")
    with pytest.raises(ParameterError, match="no node has a parameter 'nobody_has_this'"):
        load_parameter_file(path, ("plant_node", "pid_node"), known)


def test_nested_names_are_flattened(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("plant_node:\n  ros__parameters:\n    a:\n      b: 1\n")
    assert load_parameter_file(path, ("plant_node",)) == {"plant_node": {"a.b": 1}}


def test_wrong_type_names_the_parameter() -> None:
    with pytest.raises(ParameterError, match="'load_torque' must be float"):
        RigParameters.from_mapping({"load_torque": "twenty"})


def _file(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_namespaced_sections_apply_in_their_namespace(tmp_path: Path) -> None:
    flat = _file(tmp_path, "/rig1/plant_node:\n  ros__parameters:\n    kp: 1\n"
                           "rig1/pid_node:\n  ros__parameters:\n    kp: 2\n", "flat.yaml")
    nested = _file(tmp_path, "rig1:\n  plant_node:\n    ros__parameters:\n      kp: 1\n"
                             "  pid_node:\n    ros__parameters:\n      kp: 2\n", "nested.yaml")
    expected = {"plant_node": {"kp": 1}, "pid_node": {"kp": 2}}
    for path in (flat, nested):
        assert load_parameter_file(path, ("plant_node", "pid_node"),
                                   namespace="/rig1") == expected
        assert load_parameter_file(path, ("plant_node", "pid_node"),
                                   namespace="rig1") == expected  # made absolute, as rcl does
        with pytest.raises(ParameterError, match="applies to none of the nodes /plant_node"):
            load_parameter_file(path, ("plant_node", "pid_node"))  # the root namespace


def test_a_section_for_no_node_names_file_and_section(tmp_path: Path) -> None:
    path = _file(tmp_path, "/rig2/plant_node:\n  ros__parameters:\n    kp: 1\n")
    with pytest.raises(ParameterError) as info:
        load_parameter_file(path, ("plant_node", "pid_node"), namespace="/rig1")
    assert str(info.value) == (f"parameter file {path}: section '/rig2/plant_node' applies to "
                               "none of the nodes /rig1/plant_node, /rig1/pid_node")


def test_wildcards_match_tokens_of_the_name(tmp_path: Path) -> None:
    path = _file(tmp_path, "/**/plant_node:\n  ros__parameters:\n    a: 1\n"
                           "/rig1/*:\n  ros__parameters:\n    b: 2\n"
                           "/*/*:\n  ros__parameters:\n    c: 3\n")
    nodes = ("plant_node", "pid_node")
    assert load_parameter_file(path, nodes, namespace="/rig1") == {
        "plant_node": {"a": 1, "b": 2, "c": 3}, "pid_node": {"b": 2, "c": 3}}
    path.write_text("/*:\n  ros__parameters:\n    c: 3\n")  # one token: the root only
    assert load_parameter_file(path, nodes) == {"plant_node": {"c": 3}, "pid_node": {"c": 3}}
    with pytest.raises(ParameterError, match="applies to none"):
        load_parameter_file(path, nodes, namespace="/rig1")


def test_later_sections_win_as_in_rcl(tmp_path: Path) -> None:
    """rcl keeps sections in the order their names first appear; a node gets them in that
    order, so a wildcard section after a node's own one wins."""
    path = _file(tmp_path, "plant_node:\n  ros__parameters:\n    kp: 1\n"
                           "/**:\n  ros__parameters:\n    kp: 2\n")
    assert load_parameter_file(path, ("plant_node",)) == {"plant_node": {"kp": 2}}
    first = _file(tmp_path, "/**:\n  ros__parameters:\n    kp: 1\n"
                            "plant_node:\n  ros__parameters:\n    ki: 1\n", "first.yaml")
    second = _file(tmp_path, "/**:\n  ros__parameters:\n    ki: 2\n", "second.yaml")
    # the second file's /** joins the first's, which comes before plant_node
    assert load_parameter_files((first, second), ("plant_node",)) == {
        "plant_node": {"kp": 1, "ki": 1}}


def test_values_have_rcls_types(tmp_path: Path) -> None:
    path = _file(tmp_path, "plant_node:\n  ros__parameters:\n    octal: 010\n    hex: 0x10\n"
                           "    exp: 1e3\n    word: null\n    quoted: '5'\n    yes_: yes\n"
                           "    empty: []\n    huge: 1e999\n")
    assert load_parameter_file(path, ("plant_node",)) == {"plant_node": {
        "octal": 8, "hex": 16, "exp": 1000.0, "word": "null", "quoted": "5", "yes_": True,
        "empty": None, "huge": "1e999"}}


@pytest.mark.parametrize("text, reason", [
    ("plant_node:\n", "a value outside 'ros__parameters' (line 1)"),
    ("plant_node:\n  ros__parameters:\n", "'ros__parameters' must hold a mapping"),
    ("plant_node:\n  ros__parameters:\n    kp: [1, 2.0]\n", "mixes integer and double"),
    ("plant-node:\n  ros__parameters:\n    kp: 1\n", "node name 'plant-node'"),
    ("plant_node:\n  ros__parameters:\n    kp: [1\n", "not valid YAML at line 4"),
])
def test_a_file_rcl_refuses_is_one_line(tmp_path: Path, text: str, reason: str) -> None:
    path = _file(tmp_path, text)
    with pytest.raises((ParameterError, InputFileError)) as info:
        load_parameter_file(path, ("plant_node",))
    assert str(info.value).startswith(f"parameter file {path}: ")
    assert reason in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("namespace", ["/rig1/", "/1rig", "//rig", "/ri-g", 5])
def test_a_bad_namespace_is_refused(tmp_path: Path, namespace: object) -> None:
    path = _file(tmp_path, "/**:\n  ros__parameters:\n    kp: 1\n")
    with pytest.raises(ParameterError, match="namespace"):
        load_parameter_file(path, ("plant_node",), namespace=namespace)  # type: ignore[arg-type]
