"""The package's layers, read from its imports: the ROS-free layers import no ROS package,
no layer imports a higher one, and the top level holds the nodes alone."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "gear_whine_ros"
# ROS 2 client libraries, interfaces and launch: what only the ROS layer may import.
ROS_PREFIXES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "launch", "launch_ros",
                "ament_index_python")
ROS_SUFFIXES = ("_msgs", "_srvs")
# Bottom to top; each folder may import its own and every folder before it. The nodes
# (the top-level modules) and ros/ form the ROS layer over them, cli/ sits over all.
LAYERS = ("core", "contract", "physics", "control", "bag", "drive", "rig", "offline",
          "graph", "studies")
ROS_LAYER = ("ros", "nodes", "cli")
NODES = {"plant_node", "pid_node", "fxlms_node", "recorder_node", "replay_node",
         "foxglove_node", "rig_container"}
TOP_LEVEL = {"__init__", "__main__", *NODES}
# Reads the ament index only when the package runs from a ROS install (no checkout).
ROS_OPTIONAL = {"core/resources.py": {"ament_index_python.packages"}}


def _imports(path: Path) -> Iterator[str]:
    """Every module a file imports, at any level (a function's lazy import counts)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module
            if node.module == "gear_whine_ros":  # from gear_whine_ros import x (not __version__)
                yield from (f"gear_whine_ros.{alias.name}" for alias in node.names
                            if not alias.name.startswith("__"))


def _is_ros(module: str) -> bool:
    top = module.split(".", maxsplit=1)[0]
    return top in ROS_PREFIXES or top.endswith(ROS_SUFFIXES)


def _layer(module_or_path: str | Path) -> str:
    """A module's layer: its folder, or "nodes" for the top level."""
    if isinstance(module_or_path, Path):
        parts = module_or_path.relative_to(PACKAGE).with_suffix("").parts
    else:
        parts = tuple(module_or_path.split(".")[1:])
    if len(parts) == 1 and (PACKAGE / parts[0]).is_dir():  # from gear_whine_ros.physics import
        return parts[0]
    return parts[0] if len(parts) > 1 else "nodes"


def _sources() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_the_top_level_holds_the_nodes_alone() -> None:
    top = {p.stem for p in PACKAGE.glob("*.py")}
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert top == TOP_LEVEL
    assert folders == set(LAYERS) | {"ros", "cli"}


def test_the_ros_free_layers_import_no_ros() -> None:
    offenders = {}
    for path in _sources():
        if _layer(path) in ROS_LAYER:
            continue
        rel = str(path.relative_to(PACKAGE))
        ros = sorted({m for m in _imports(path) if _is_ros(m)} - ROS_OPTIONAL.get(rel, set()))
        if ros:
            offenders[rel] = ros
    assert offenders == {}


def test_no_layer_imports_a_higher_one() -> None:
    offenders = {}
    checked = 0
    for path in _sources():
        layer = _layer(path)
        if layer not in LAYERS:
            continue
        checked += 1
        allowed = LAYERS[: LAYERS.index(layer) + 1]
        bad = sorted({m for m in _imports(path) if m.startswith("gear_whine_ros.")
                      and _layer(m) not in allowed})
        if bad:
            offenders[str(path.relative_to(PACKAGE))] = bad
    print(f"\n{checked} modules in {len(LAYERS)} layers, bottom to top: "
          f"{' < '.join(LAYERS)}; over them {', '.join(ROS_LAYER)}; offenders: {offenders}")
    assert offenders == {}


def test_ros_helpers_import_no_node_or_command_line() -> None:
    offenders = {}
    for path in (PACKAGE / "ros").rglob("*.py"):
        bad = sorted({m for m in _imports(path) if m.startswith("gear_whine_ros.")
                      and _layer(m) in ("nodes", "cli")})
        if bad:
            offenders[str(path.relative_to(PACKAGE))] = bad
    assert offenders == {}


def test_the_checks_can_fail() -> None:
    """A module that imports rclpy is found; an import of a higher layer is seen."""
    assert any(_is_ros(m) for m in _imports(PACKAGE / "fxlms_node.py"))
    assert not any(_is_ros(m) for m in _imports(PACKAGE / "offline" / "simulate.py"))
    assert _layer("gear_whine_ros.studies.analysis") == "studies"
    assert _layer(PACKAGE / "plant_node.py") == "nodes"
    assert "gear_whine_ros.offline.simulate" in set(
        _imports(PACKAGE / "offline" / "identification.py"))
