"""package.xml declares what the installed package imports: every third-party module the
code imports (found by reading it, not listed by hand) has its rosdep key in package.xml,
or, where rosdep has no key, is pinned in requirements.txt and named here."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
INSTALLED = ("gear_whine_ros", "launch")  # what colcon installs: the package, its launch

# Import name -> rosdep key (ros/rosdistro rosdep/base.yaml, python.yaml; ROS packages
# by their own names). "-pip" keys install from PyPI through rosdep.
ROSDEP_KEYS = {
    "ament_index_python": "ament_index_python",
    "builtin_interfaces": "builtin_interfaces",
    "can": "python3-can",
    "canopen": "canopen-pip",
    "cantools": "python3-cantools-pip",
    "diagnostic_msgs": "diagnostic_msgs",
    "geometry_msgs": "geometry_msgs",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "matplotlib": "python3-matplotlib",
    "numba": "python3-numba",
    "numpy": "python3-numpy",
    "rcl_interfaces": "rcl_interfaces",
    "rclpy": "rclpy",
    "rosbags": "python3-rosbags-pip",
    "rosgraph_msgs": "rosgraph_msgs",
    "scipy": "python3-scipy",
    "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs",
    "std_srvs": "std_srvs",
    "yaml": "python3-yaml",
}
# No rosdep key exists (rosdistro, checked 2026-08): pinned in requirements.txt, by
# their PyPI names.
PIP_ONLY = {"foxglove": "foxglove-sdk", "lz4": "lz4", "zstandard": "zstandard",
            "distributed": "distributed"}


def imported_modules() -> set[str]:
    """Top-level third-party modules imported anywhere in the installed code."""
    found = set()
    for folder in INSTALLED:
        for path in (REPO / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    found.update(alias.name.split(".")[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != "gear_whine_ros"}


def test_every_import_has_its_rosdep_key_in_package_xml() -> None:
    imports = imported_modules()
    unknown = imports - set(ROSDEP_KEYS) - set(PIP_ONLY)
    assert not unknown, f"imports without a rosdep key or a pip pin: {sorted(unknown)}"
    root = ET.parse(REPO / "package.xml").getroot()
    declared = {e.text for tag in ("exec_depend", "depend") for e in root.iterfind(tag)}
    missing = {ROSDEP_KEYS[m] for m in imports & set(ROSDEP_KEYS)} - declared
    assert not missing, f"package.xml lacks exec_depend {sorted(missing)}"
    unused = declared - {ROSDEP_KEYS[m] for m in imports & set(ROSDEP_KEYS)}
    assert not unused, f"package.xml declares what the code does not import: {sorted(unused)}"


def test_modules_without_a_rosdep_key_are_pinned() -> None:
    pinned = {line.split("==")[0].strip().lower()
              for line in (REPO / "requirements.txt").read_text().splitlines()
              if "==" in line and not line.startswith("#")}
    for module in imported_modules() & set(PIP_ONLY):
        assert PIP_ONLY[module] in pinned, module
