"""gear-whine rig --foxglove [PORT]: the live view is an optional node of the graph."""

from __future__ import annotations

import dataclasses
import socket
from pathlib import Path

import pytest
import yaml

from gear_whine_ros.cli import main as cli
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.graph.plan import FOXGLOVE, load_graph_parameters, nodes
from gear_whine_ros.graph.rig_launcher import prepare
from gear_whine_ros.rig.foxglove_bridge import DEFAULT_PORT, FoxgloveOptions


def test_live_view_is_optional_and_starts_before_the_plant() -> None:
    assert FOXGLOVE not in nodes("B") and FOXGLOVE not in nodes("none")
    assert [n.name for n in nodes("B", foxglove=True)] == [
        "recorder_node", "pid_node", "fxlms_node", "foxglove_node", "plant_node"]
    assert [n.name for n in nodes("none", foxglove=True)][-2:] == ["foxglove_node",
                                                                    "plant_node"]


def test_graph_knows_the_nodes_parameters() -> None:
    assert {f.name for f in dataclasses.fields(FoxgloveOptions)} == FOXGLOVE.parameters


def test_rig_writes_the_port_into_the_overrides(tmp_path: Path) -> None:
    files, _ = prepare("B", 1.0, tmp_path / "run", foxglove=0)
    overrides = yaml.safe_load((tmp_path / "run" / "overrides.yaml").read_text())
    assert overrides["/foxglove_node"] == {"ros__parameters": {"port": 0}}
    assert load_graph_parameters(tuple(files))["foxglove_node"]["port"] == 0


def test_rig_without_the_view_writes_no_section(tmp_path: Path) -> None:
    prepare("B", 1.0, tmp_path / "run")
    assert "foxglove_node" not in yaml.safe_load((tmp_path / "run" / "overrides.yaml")
                                                 .read_text())


def test_rig_refuses_a_port_in_use_before_anything_runs(tmp_path: Path) -> None:
    with socket.socket() as other:
        other.bind(("127.0.0.1", 0))
        other.listen()
        port = other.getsockname()[1]
        with pytest.raises(ParameterError, match=f"127.0.0.1:{port}"):
            prepare("B", 1.0, tmp_path / "run", foxglove=port)
    assert not (tmp_path / "run").exists()


def test_cli_option_takes_an_optional_port() -> None:
    base = ["rig", "--controller", "B", "--duration", "1", "--out", "x"]
    assert cli._parser().parse_args(base).foxglove is None
    assert cli._parser().parse_args([*base, "--foxglove"]).foxglove == DEFAULT_PORT
    assert cli._parser().parse_args([*base, "--foxglove", "0"]).foxglove == 0
    assert cli._parser().parse_args(["rig", "--foxglove", "9000", *base[1:]]).foxglove == 9000


@pytest.mark.parametrize("port", ["65536", "-1", "http"])
def test_cli_bad_port_is_a_usage_error(port: str, capsys) -> None:
    with pytest.raises(SystemExit) as end:
        cli.main(["rig", "--controller", "B", "--duration", "1", "--out", "x",
                  "--foxglove", port])
    assert end.value.code == 2
    assert "--foxglove" in capsys.readouterr().err
