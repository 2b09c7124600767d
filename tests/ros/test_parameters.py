"""ROS parameters declared from the core dataclasses: descriptors, overrides, clear errors."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.ros.parameters import declare
from tests.ros.ros_domain import ros_domain
from tests.support import ROS_DOMAINS

DOMAIN_ID = ROS_DOMAINS.new()  # nodes here never talk to each other


@pytest.fixture(scope="module", autouse=True)
def ros_context():
    with ros_domain(DOMAIN_ID):
        yield


def _node(name: str, **overrides: object) -> Node:
    return Node(name, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def test_rig_parameters_are_declared_with_descriptors_and_defaults() -> None:
    node = _node("plant_node")
    try:
        params = declare(node, RigParameters)
        assert params == RigParameters()
        d = node.describe_parameter("mass_gear")
        assert "[kg]" in d.description and "docs/model.md" in d.description
        assert d.floating_point_range[0].from_value == 0.0
        assert node.describe_parameter("teeth_gear").integer_range[0].to_value == 400
        assert "xu, none" in node.describe_parameter("friction").additional_constraints
    finally:
        node.destroy_node()


def test_overrides_reach_the_dataclass() -> None:
    node = _node("plant_node_2", load_torque=15.0, friction="none")
    try:
        params = declare(node, RigParameters)
        assert params.load_torque == 15.0 and params.friction == "none"
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("name", "value", "message"), [
    ("mass_gear", -1.0, "mass_gear"),
    ("teeth_gear", 5, "teeth_gear"),
    ("friction", "magic", "friction"),
])
def test_bad_values_are_a_parameter_error_naming_the_parameter(name: str, value: object,
                                                               message: str) -> None:
    node = _node(f"bad_{name}", **{name: value})
    try:
        with pytest.raises(ParameterError, match=message):
            declare(node, RigParameters)
    finally:
        node.destroy_node()


def test_controller_dataclasses_declare_too() -> None:
    node = _node("fxlms_node", step_size=30.0, harmonics=[1, 2])
    try:
        config = declare(node, FxlmsConfig)
        assert config.step_size == 30.0 and config.harmonics == (1, 2)
        assert declare(node, PidGains, prefix="pid.") == PidGains()
    finally:
        node.destroy_node()
