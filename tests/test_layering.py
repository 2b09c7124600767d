"""The package's layers, read from its imports: the ROS-free core imports no ROS package,
and no lower layer imports a higher one."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "gear_whine_ros"
# ROS 2 client libraries, interfaces and launch: what only the ROS layer may import.
ROS_PREFIXES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "launch", "launch_ros")
ROS_SUFFIXES = ("_msgs", "_srvs")
# The ROS layer: the nodes, their helpers in ros/, what runs several of them, and the
# bag commands' replay (a node). Everything else is the ROS-free core.
ROS_LAYER = ("ros", "plant_node", "pid_node", "fxlms_node", "recorder_node", "replay_node",
             "foxglove_node", "rig_container", "cli_bags")
# Modules every layer may use: the errors, the compiled-code setup, the options
# machinery, the contracts of topics and error signals, where the shipped files are.
BASE = {"gear_whine_ros", "gear_whine_ros.errors", "gear_whine_ros.jit",
        "gear_whine_ros.options", "gear_whine_ros.topics", "gear_whine_ros.error_signals",
        "gear_whine_ros.resources"}
# Each lower layer and the layers it may import besides BASE.
ALLOWED = {
    "physics": {"physics"},
    "control": {"physics", "control"},
    "bag": {"physics", "bag"},
    "drive": {"physics", "control", "drive"},
}


def _imports(path: Path) -> Iterator[str]:
    """Every module a file imports, at any level (a function's lazy import counts)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def _is_ros(module: str) -> bool:
    top = module.split(".", maxsplit=1)[0]
    return top in ROS_PREFIXES or top.endswith(ROS_SUFFIXES)


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def test_the_core_imports_no_ros() -> None:
    offenders = {}
    for path in PACKAGE.rglob("*.py"):
        if _layer(path) in ROS_LAYER:
            continue
        ros = sorted({m for m in _imports(path) if _is_ros(m)})
        if ros:
            offenders[str(path.relative_to(PACKAGE))] = ros
    assert offenders == {}


def test_no_lower_layer_imports_a_higher_one() -> None:
    offenders = {}
    for layer, allowed in ALLOWED.items():
        for path in (PACKAGE / layer).rglob("*.py"):
            bad = sorted(m for m in _imports(path) if m.startswith("gear_whine_ros")
                         and m not in BASE and m.split(".")[1] not in allowed)
            if bad:
                offenders[str(path.relative_to(PACKAGE))] = bad
    print(f"\nlayers checked: {', '.join(ALLOWED)} (each on BASE and {ALLOWED})")
    assert offenders == {}


def test_the_check_tells_a_ros_module_from_a_core_one() -> None:
    """The checks above can fail: a module that imports rclpy is found."""
    probe = PACKAGE / "fxlms_node.py"
    assert any(_is_ros(m) for m in _imports(probe))
    assert not any(_is_ros(m) for m in _imports(PACKAGE / "simulate.py"))
