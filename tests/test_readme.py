"""The README's generated tables match the code, so the documentation cannot drift."""

from __future__ import annotations

from pathlib import Path

from gear_whine_ros.drive.bus_load import load_table
from gear_whine_ros.drive.drive_options import DriveOptions
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import parameter_table
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.topics import (
    mesh_fields_markdown_table,
    topics_markdown_table,
    transport_topics_markdown_table,
)
from gear_whine_ros.transport import layouts_markdown_table

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def _block(name: str) -> str:
    begin, end = f"<!-- {name}:begin -->\n", f"\n<!-- {name}:end -->"
    return README[README.index(begin) + len(begin) : README.index(end)]


def test_topic_table_is_current() -> None:
    assert _block("topics") == topics_markdown_table()


def test_transport_tables_are_current() -> None:
    assert _block("transport-topics") == transport_topics_markdown_table()
    assert _block("block-layouts") == layouts_markdown_table()


def test_mesh_field_table_is_current() -> None:
    assert _block("mesh-fields") == mesh_fields_markdown_table()


def test_bus_load_table_is_current() -> None:
    rate = DriveOptions().send_rate
    assert _block("bus-load") == load_table({"odrive": rate, "cia402": rate})


def test_parameter_table_is_current() -> None:
    assert _block("parameters") == parameter_table()


def test_sensor_parameter_table_is_current() -> None:
    assert _block("sensor-parameters") == parameter_table(SensorParameters)


def test_inverter_parameter_table_is_current() -> None:
    assert _block("inverter-parameters") == parameter_table(InverterParameters)


def test_readme_names_the_two_commands_and_ci_runs_the_test_one() -> None:
    assert "bash scripts/main.sh" in README
    assert "bash scripts/test.sh" in README
    ci = (Path(__file__).resolve().parents[1] / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in ci


def test_the_project_cites_its_own_docs_not_outside_files() -> None:
    """Everything the code, tests and docs cite is in the repository: docs/model.md, not
    a file outside it."""
    repo = Path(__file__).resolve().parents[1]
    assert (repo / "docs" / "model.md").is_file()
    outside = []
    for folder in ("gear_whine_ros", "tests", "docs", "config", "scripts", "bench", "launch"):
        for path in (repo / folder).rglob("*"):
            if (path.suffix in {".py", ".md", ".yaml", ".sh", ".txt"} and path.is_file()
                    and path != Path(__file__).resolve()):  # this test names them
                text = path.read_text(errors="replace")
                if "../shared" in text or "model-sources" in text:
                    outside.append(str(path.relative_to(repo)))
    for name in ("README.md", "requirements.txt", "requirements-jazzy.txt"):
        text = (repo / name).read_text()
        if "../shared" in text or "model-sources" in text:
            outside.append(name)
    assert outside == [], outside
