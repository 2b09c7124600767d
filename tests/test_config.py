"""The shipped parameter file loads and equals the documented defaults (so it cannot drift)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from gear_whine_ros.config import load_parameter_file
from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.errors import ParameterError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.plant_options import PlantOptions
from gear_whine_ros.transport import Transport

CONFIG = Path(__file__).resolve().parents[1] / "config" / "rig.yaml"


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
