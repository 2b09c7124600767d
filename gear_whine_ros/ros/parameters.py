"""ROS 2 parameters of the nodes, declared from the core's validated dataclasses.

One source of truth: each field of RigParameters (and of the controller dataclasses)
becomes a ROS parameter with its default, its description (unit, source) and its range
as a FloatingPointRange / IntegerRange, so `ros2 param describe` shows them. Reading
them back goes through the dataclass's own validation, so a bad value in a parameter
file stops the node at start with the dataclass's message naming the parameter and
its allowed range (the node prints it as one line).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from gear_whine_ros.core.errors import ParameterError

T = TypeVar("T")

# ROS ranges need finite bounds; an open bound becomes the largest finite double.
_BIG = 1.7976931348623157e308


def descriptor(f: dataclasses.Field) -> ParameterDescriptor:
    """The ROS descriptor of one dataclass field (from its metadata, if any)."""
    meta = f.metadata or {}
    unit = meta.get("unit", "")
    text = meta.get("description", f.name)
    source = meta.get("source", "")
    description = f"{text} [{unit}]" + (f" (source: {source})" if source else "")
    d = ParameterDescriptor(name=f.name, description=description)
    choices = meta.get("choices")
    if choices:
        d.additional_constraints = "one of: " + ", ".join(choices)
        return d
    low, high = meta.get("low"), meta.get("high")
    if low is None or high is None:
        return d
    lo = low if math.isfinite(low) else -_BIG
    hi = high if math.isfinite(high) else _BIG
    if isinstance(f.default, bool):
        return d
    if isinstance(f.default, int):
        d.integer_range = [IntegerRange(from_value=int(max(lo, -2**63)),
                                        to_value=int(min(hi, 2**63 - 1)), step=1)]
    elif isinstance(f.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def declare_value(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare one parameter outside the dataclasses; a wrong type is a ParameterError."""
    try:
        return node.declare_parameter(name, default,
                                      ParameterDescriptor(description=description)).value
    except ParameterException as exc:
        raise ParameterError(f"parameter '{name}': {exc}") from None


def declare(node: Node, cls: type[T], prefix: str = "") -> T:
    """Declare every field of `cls` on the node and build a validated instance.

    A value outside the ROS range is refused by rclpy at declaration; the dataclass
    then checks the rest (open bounds, types, choices). Both end in ParameterError.
    """
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default = f.default
        if isinstance(default, tuple):
            default = list(default)
        name = prefix + f.name
        try:
            value = node.declare_parameter(name, default, descriptor(f)).value
        except ParameterException as exc:
            raise ParameterError(f"parameter '{name}': {exc}") from None
        values[f.name] = tuple(value) if isinstance(f.default, tuple) else value
    from_mapping = getattr(cls, "from_mapping", None)
    try:
        if from_mapping is not None:
            return from_mapping(values, origin=f"node {node.get_name()}")
        return cls(**values)
    except ParameterError:
        raise  # says which parameter already (and from_mapping names the node)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"node {node.get_name()}: {exc}") from None
