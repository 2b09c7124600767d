"""Loading ROS 2 parameter YAML files (``config/*.yaml``) for the nodes and the offline runner.

The files are standard ``ros2 run ... --ros-args --params-file`` files:

    plant_node:
      ros__parameters:
        load_torque: 20.0
    pid_node:
      ros__parameters:
        kp: 2.5

A ``/**`` section applies to every node that has the parameter (as ROS applies it
to every node, where a node ignores what it does not declare); a wildcard key no node
knows, an unknown section or an unknown parameter is an error naming the file, the
section and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from gear_whine_ros.errors import InputFileError, ParameterError, read_text_file

WILDCARD = "/**"
ROS_PARAMETERS = frozenset({"use_sim_time"})  # every ROS node has these


def read_yaml_file(path: Path) -> Any:
    """The YAML document of a parameter file, or an InputFileError naming file and line."""
    text = read_text_file(path, "parameter file")
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise InputFileError(f"parameter file {path}: not valid YAML{where}") from None


def load_parameter_file(path: str | Path, nodes: tuple[str, ...],
                        known: dict[str, set[str]] | None = None) -> dict[str, dict[str, Any]]:
    """Parameters per node name, the wildcard section merged under each node's own.

    known: the parameter names of each node; with it a wildcard key goes only to the
    nodes that know it (and must be known to one), without it to every node.
    """
    path = Path(path)
    data = read_yaml_file(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError(f"parameter file {path}: top level must be a mapping of node names")
    result: dict[str, dict[str, Any]] = {node: {} for node in nodes}
    sections = sorted(data, key=lambda name: name != WILDCARD)  # wildcard first
    for name in sections:
        section = data[name]
        node = str(name).lstrip("/")
        if name != WILDCARD and node not in nodes:
            raise ParameterError(
                f"parameter file {path}: unknown node section '{name}' "
                f"(known: {', '.join((WILDCARD, *nodes))})"
            )
        if not isinstance(section, dict) or set(section) != {"ros__parameters"}:
            raise ParameterError(
                f"parameter file {path}: section '{name}' must hold exactly 'ros__parameters'"
            )
        params = section["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParameterError(
                f"parameter file {path}: '{name}.ros__parameters' must be a mapping"
            )
        flat = _flatten(params)
        if name != WILDCARD:
            result[node].update(flat)
            continue
        for key, value in flat.items():
            targets = [n for n in nodes
                       if known is None or key in known.get(n, set()) or key in ROS_PARAMETERS]
            if not targets:
                raise ParameterError(
                    f"parameter file {path}: section '{WILDCARD}': no node has a parameter "
                    f"'{key}'"
                )
            for target in targets:
                result[target].setdefault(key, value)  # a node's own section wins
    return result


def _flatten(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """ROS nests dotted parameter names as mappings; flatten them back to 'a.b'."""
    flat: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat
