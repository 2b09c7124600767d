"""launch/rig.launch.py: valid Python built from graph/plan.py (launch_ros is not
installable here, docs/graph.md "ROS 2 package layout", so it is checked as source, not
run)."""

from __future__ import annotations

import ast
from pathlib import Path

LAUNCH = Path(__file__).resolve().parents[2] / "launch" / "rig.launch.py"


def test_launch_file_takes_nodes_and_parameter_files_from_graph() -> None:
    tree = ast.parse(LAUNCH.read_text(), str(LAUNCH))
    imports = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
               for a in n.names}
    assert ("gear_whine_ros.graph.plan", "processes") in imports
    assert ("gear_whine_ros.graph.plan", "parameter_files") in imports
    assert ("gear_whine_ros.graph.plan", "launch_compose") in imports  # compose:=auto
    functions = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    # No node names spelled out in the launch file: they come from graph.plan.processes().
    literals = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert not literals & {"pid_node", "fxlms_node", "recorder_node"}


def test_the_launch_ends_when_the_plant_exits() -> None:
    tree = ast.parse(LAUNCH.read_text(), str(LAUNCH))
    calls = {n.func.id for n in ast.walk(tree)
             if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert {"RegisterEventHandler", "OnProcessExit", "EmitEvent", "Shutdown"} <= calls
    handler = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                   and isinstance(n.func, ast.Name) and n.func.id == "OnProcessExit")
    assert {k.arg for k in handler.keywords} == {"target_action", "on_exit"}
