"""graph/plan.py: the node list and the shipped per-controller parameter files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.graph.plan import (
    CONTROLLER_SETUPS,
    composed_by_default,
    files_transport,
    launch_compose,
    load_graph_parameters,
    nodes,
    parameter_files,
    processes,
    validate,
)
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.plant_options import PlantOptions


@pytest.mark.parametrize("controller", CONTROLLER_SETUPS)
def test_shipped_files_of_each_setup_are_the_defaults(controller: str) -> None:
    files = parameter_files(controller)
    assert all(path.is_file() for path in files), files
    setup = validate(controller, load_graph_parameters(files))
    assert setup.rig == RigParameters()
    assert setup.gains == PidGains()
    assert setup.plant == PlantOptions(fxlms=controller != "none")
    if controller == "none":
        assert setup.fxlms is None
    else:
        assert setup.fxlms == FxlmsConfig(error_signal=CONTROLLERS[controller])
        assert setup.fxlms_options == {"control_start": 0.5, "weights_every": 10,
                                       "secondary_path": ""}


def test_node_order_puts_the_plant_last_and_the_fxlms_only_with_a_controller() -> None:
    assert [n.name for n in nodes("none")] == ["recorder_node", "pid_node", "plant_node"]
    assert [n.name for n in nodes("B")] == ["recorder_node", "pid_node", "fxlms_node",
                                           "plant_node"]
    assert [n.name for n in nodes("D")] == [n.name for n in nodes("B")]
    with pytest.raises(ParameterError, match="controller 'E'"):
        nodes("E")


def test_a_container_holds_the_plant_and_its_controllers_and_lockstep_samples_compose(
) -> None:
    composed = processes("B", compose=True)
    assert [p.name for p in composed] == ["recorder_node", "rig_container"]
    assert composed[-1].arguments == ("pid_node", "fxlms_node", "plant_node")
    assert [p.name for p in processes("B")] == [n.name for n in nodes("B")]
    assert composed_by_default("samples", "lockstep")
    assert not composed_by_default("samples", "realtime")
    assert not composed_by_default("blocks", "lockstep")


@pytest.mark.parametrize(("value", "transport", "mode", "composed"), [
    ("auto", "samples", "lockstep", True), ("auto", "samples", "realtime", False),
    ("auto", "blocks", "lockstep", False), ("True", "blocks", "realtime", True),
    ("false", "samples", "lockstep", False)])
def test_the_launch_files_compose_argument(value: str, transport: str, mode: str,
                                           composed: bool) -> None:
    assert launch_compose(value, transport, mode) is composed


def test_a_compose_argument_that_is_no_choice_is_refused() -> None:
    with pytest.raises(ParameterError, match="compose:='yes': true, false or auto"):
        launch_compose("yes", "blocks", "lockstep")


def test_the_launch_file_reads_the_transport_of_the_files(tmp_path: Path) -> None:
    assert files_transport(parameter_files("B")) == "blocks"
    extra = _file(tmp_path, "/rig1/plant_node:\n  ros__parameters:\n    transport: samples\n")
    assert files_transport((*parameter_files("B"), extra), "/rig1") == "samples"


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    return path


def test_later_files_win(tmp_path: Path) -> None:
    extra = _file(tmp_path, "plant_node:\n  ros__parameters:\n    load_torque: 12.5\n"
                            "pid_node:\n  ros__parameters:\n    load_torque: 12.5\n")
    params = load_graph_parameters((*parameter_files("none"), extra))
    assert validate("none", params).rig.load_torque == 12.5


def test_nodes_that_disagree_on_the_rig_are_refused(tmp_path: Path) -> None:
    extra = _file(tmp_path, "plant_node:\n  ros__parameters:\n    load_torque: 12.5\n")
    params = load_graph_parameters((*parameter_files("B"), extra))
    with pytest.raises(ParameterError, match=r"disagree on the parameter.*load_torque"):
        validate("B", params)


def test_unknown_parameter_of_a_node_is_named(tmp_path: Path) -> None:
    extra = _file(tmp_path, "fxlms_node:\n  ros__parameters:\n    stepsize: 3.0\n")
    with pytest.raises(ParameterError, match="unknown parameter 'stepsize' of node fxlms_node"):
        load_graph_parameters((*parameter_files("B"), extra))


def test_plant_without_fxlms_for_a_controller_is_refused(tmp_path: Path) -> None:
    extra = _file(tmp_path, "plant_node:\n  ros__parameters:\n    fxlms: false\n")
    with pytest.raises(ParameterError, match="'fxlms' = False does not match controller B"):
        validate("B", load_graph_parameters((*parameter_files("B"), extra)))


def test_recorder_waiting_for_weights_without_fxlms_is_refused(tmp_path: Path) -> None:
    extra = _file(tmp_path, "recorder_node:\n  ros__parameters:\n    fxlms: true\n")
    with pytest.raises(ParameterError, match="recorder_node parameter 'fxlms' = True does "
                       "not match controller none"):
        validate("none", load_graph_parameters((*parameter_files("none"), extra)))


def test_recorder_window_below_two_blocks_is_refused(tmp_path: Path) -> None:
    extra = _file(tmp_path, "plant_node:\n  ros__parameters:\n    recorder_window: 39\n")
    with pytest.raises(ParameterError, match=r"'recorder_window' = 39 must hold two control "
                       r"blocks \(>= 40 ticks\)"):
        validate("B", load_graph_parameters((*parameter_files("B"), extra)))


def test_bad_plant_option_names_the_parameter(tmp_path: Path) -> None:
    extra = _file(tmp_path, "plant_node:\n  ros__parameters:\n    mode: sometimes\n")
    with pytest.raises(ParameterError, match="'mode' = 'sometimes' is not one of lockstep"):
        validate("none", load_graph_parameters((*parameter_files("none"), extra)))


def test_the_setups_are_the_controllers() -> None:
    assert ("none", *CONTROLLERS) == CONTROLLER_SETUPS


def test_reading_the_graph_compiles_nothing() -> None:
    """What the launch file uses loads no numba, scipy or ROS (a fresh interpreter)."""
    probe = ("import sys; from gear_whine_ros.graph import plan as graph; "
             "graph.processes('B', foxglove=True, compose=True); "
             "graph.files_transport(graph.parameter_files('B')); "
             "print(sorted({'numba', 'scipy', 'rclpy'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=60, check=True, cwd=Path(__file__).resolve().parents[2])
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
