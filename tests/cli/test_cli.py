"""The ``gear-whine`` command: user errors end in one line and exit code 2, never a traceback."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gear_whine_ros.cli.main import TRANSPORT_CHOICES
from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.transport import TRANSPORTS

REPO = Path(__file__).resolve().parents[2]
M_L_OVER_R_BP = 20.0 / (0.048 * 0.9396926207859084)  # F_N that carries M_L [N], ~443.4


def gear_whine(*args: str, cwd: Path, process: bool = False) -> subprocess.CompletedProcess:
    """The command's exit code and output: in this interpreter (an exception that escapes
    fails the test as a traceback would), or with `process` as `python -m gear_whine_ros`
    (what a user runs; each start costs about 2 s of imports)."""
    if process:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
        return subprocess.run([sys.executable, "-m", "gear_whine_ros", *args], cwd=cwd,
                              env=env, capture_output=True, text=True, timeout=120,
                              check=False)
    out, err, before = io.StringIO(), io.StringIO(), Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli_main(list(args))
            except SystemExit as exc:  # argparse's usage errors
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(before)
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def plant_config(tmp_path: Path, body: str, name: str = "params.yaml") -> Path:
    path = tmp_path / name
    path.write_text(f"plant_node:\n  ros__parameters:\n{body}")
    return path


def assert_user_error(result: subprocess.CompletedProcess, *needles: str) -> str:
    """Exit 2, exactly one stderr line 'gear-whine: error: ...' holding every needle."""
    assert "Traceback" not in result.stderr, result.stderr
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith("gear-whine: error: "), line
    for needle in needles:
        assert needle in line, (needle, line)
    return line


def test_unknown_config_key(tmp_path: Path) -> None:
    """As a process: the one line and exit code 2 are what the user's shell gets."""
    config = plant_config(tmp_path, "    no_such_key: 1\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path,
                        process=True)
    assert_user_error(result, "unknown parameter 'no_such_key'", str(config))


def test_negative_mass(tmp_path: Path) -> None:
    config = plant_config(tmp_path, "    mass_gear: -1.0\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, "'mass_gear'", "-1.0", "allowed range (0, inf] kg")


def test_wrong_type(tmp_path: Path) -> None:
    config = plant_config(tmp_path, "    load_torque: twenty\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, "'load_torque' must be float", str(config))


def test_contact_ratio_out_of_range(tmp_path: Path) -> None:
    config = plant_config(tmp_path, "    teeth_gear: 12\n    teeth_pinion: 12\n"
                                    "    addendum_coefficient: 0.5\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    line = assert_user_error(result, "contact ratio", "allowed range (1, 2)",
                             "addendum_coefficient")
    assert re.search(r"contact ratio 0\.80\d", line)


def test_unreadable_stiffness_table(tmp_path: Path) -> None:
    config = plant_config(tmp_path, "    stiffness_table: /nonexistent.csv\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, "stiffness_table", "/nonexistent.csv")


def test_output_parent_does_not_exist(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.01", "--out", "/nonexistent/dir/bag",
                        cwd=tmp_path)
    assert_user_error(result, "--out /nonexistent/dir/bag", "/nonexistent/dir")


def test_output_exists(tmp_path: Path) -> None:
    existing = tmp_path / "bag"
    existing.mkdir()
    result = gear_whine("simulate", "--duration", "0.01", "--out", str(existing), cwd=tmp_path)
    assert_user_error(result, str(existing), "exists")
    assert list(existing.iterdir()) == []  # untouched


def test_malformed_yaml(tmp_path: Path) -> None:
    config = tmp_path / "broken.yaml"
    config.write_text("plant_node:\n  ros__parameters:\n    kp: [1, 2\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, str(config), "not valid YAML")


def test_missing_config_file(tmp_path: Path) -> None:
    config = tmp_path / "absent.yaml"
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, str(config), "cannot read")


def test_unknown_node_section(tmp_path: Path) -> None:
    config = tmp_path / "nodes.yaml"
    config.write_text("fxlms_nod:\n  ros__parameters:\n    mu: 0.1\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, "section 'fxlms_nod' applies to none of the nodes", "/plant_node",
                      "/pid_node")


def test_unknown_pid_key(tmp_path: Path) -> None:
    config = tmp_path / "pid.yaml"
    config.write_text("pid_node:\n  ros__parameters:\n    kq: 1.0\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, "unknown parameter 'kq'", str(config))


def test_time_step_out_of_range(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.01", "--dt", "0.001", cwd=tmp_path)
    assert_user_error(result, "'time_step'", "0.001", "[1e-07, 0.0001] s")


@pytest.mark.parametrize("value", ["-1", "0", "inf", "abc"])
def test_bad_duration_is_an_argparse_error(tmp_path: Path, value: str) -> None:
    result = gear_whine("simulate", "--duration", value, cwd=tmp_path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "argument --duration" in result.stderr
    assert result.stdout == ""


def test_binary_config_file(tmp_path: Path) -> None:
    config = tmp_path / "binary.yaml"
    config.write_bytes(b"\xff\xfe\x81 plant_node \x80")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, str(config))


def test_binary_stiffness_table(tmp_path: Path) -> None:
    table = tmp_path / "binary.csv"
    table.write_bytes(b"\xff\xfe\x81\x80 not a table")
    config = plant_config(tmp_path, f"    stiffness_table: {table}\n")
    result = gear_whine("simulate", "--duration", "0.01", "--config", str(config), cwd=tmp_path)
    assert_user_error(result, str(table))


def test_negative_stiffness_points(tmp_path: Path) -> None:
    result = gear_whine("stiffness", "--out", str(tmp_path / "k.csv"), "--points", "-1",
                        cwd=tmp_path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr


def _value(stdout: str, label: str) -> float:
    match = re.search(rf"^{re.escape(label)}\s+(-?[\d.]+)", stdout, flags=re.MULTILINE)
    assert match, (label, stdout)
    return float(match.group(1))


def test_good_run_prints_the_summary(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.05", "--quiet", cwd=tmp_path,
                        process=True)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    out = result.stdout
    assert _value(out, "mesh frequency reached") == pytest.approx(200.0, rel=0.005)
    assert 0.5 < _value(out, "TE peak-to-peak") < 5.0  # [um], ~1.9
    assert _value(out, "F_N mean") == pytest.approx(M_L_OVER_R_BP, rel=0.03)
    assert 0.3 < _value(out, "friction power loss") < 3.0  # [W], ~1
    assert _value(out, "simulated") == pytest.approx(0.05, abs=1e-9)
    assert _value(out, "wall time") > 0.0
    assert _value(out, "real-time factor") > 0.0
    assert re.search(r"^F_N mean .* N \(peak-to-peak [\d.]+ N\)$", out, flags=re.MULTILINE)
    assert list(tmp_path.iterdir()) == []  # no --out: nothing written


def test_params_prints_every_parameter(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["params"]) == 0
    out = capsys.readouterr().out
    rig, rest = out.strip().split("\n\nThe rig's sensors (plant_node too; ideal by "
                                  "default):\n\n")
    sensors, inverter = rest.split("\n\nThe drive's inverter (plant_node too; ideal by "
                                   "default):\n\n")
    for table, cls in ((rig, RigParameters), (sensors, SensorParameters),
                       (inverter, InverterParameters)):
        lines = table.splitlines()
        assert lines[0].startswith("| parameter | default | unit |")
        assert set(lines[1]) <= {"|", "-"}
        names = [f.name for f in dataclasses.fields(cls)]
        assert len(lines) == len(names) + 2
        for name, line in zip(names, lines[2:], strict=True):
            assert line.startswith(f"| `{name}` |"), line
            assert line.count("|") == 7, line  # six columns


@pytest.mark.slow
def test_simulate_with_controller_b(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.6", "--controller", "B", "--quiet",
                        cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert ("FxLMS                   gear_bearing_loa, orders 1 2 3, step 20 1/s (bound 100), "
            "on at 0.5 s") in result.stdout  # the bound: f_mesh / 2 for an acceleration


def test_secondary_path_not_covering_the_orders(tmp_path: Path) -> None:
    table = tmp_path / "s.csv"
    table.write_text("# error_signal: gear_bearing_loa\nfrequency_hz,real,imag\n"
                     "50,1,0\n450,1,0\n")
    result = gear_whine("simulate", "--duration", "0.6", "--controller", "B",
                        "--secondary-path", str(table), cwd=tmp_path)
    assert_user_error(result, str(table), "covers 50-450 Hz", "need 600 Hz")


def test_secondary_path_with_wrong_columns(tmp_path: Path) -> None:
    table = tmp_path / "s.csv"
    table.write_text("# error_signal: gear_bearing_loa\nf,re,im\n50,1,0\n900,1,0\n")
    result = gear_whine("simulate", "--duration", "0.6", "--controller", "B",
                        "--secondary-path", str(table), cwd=tmp_path)
    assert_user_error(result, str(table), "missing column(s) frequency_hz, real, imag")


def test_step_size_over_the_bound(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.6", "--controller", "A", "--step-size",
                        "500", cwd=tmp_path)
    assert_user_error(result, "'step_size' = 500 1/s", "(0, 83.7] 1/s",
                      "gear_angular_acceleration")  # the harmonic table's bound (blocks)


def test_fxlms_options_need_a_controller(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.1", "--step-size", "10", cwd=tmp_path)
    assert_user_error(result, "need --controller")


@pytest.mark.slow
def test_identify_writes_a_loadable_table(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    result = gear_whine("identify", "--error", "C", "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "order 3 (600 Hz)" in result.stdout and "sine dwell" in result.stdout
    assert load_secondary_path(out).error_signal == "pinion_angular_acceleration"


def test_analyze_a_missing_bag(tmp_path: Path) -> None:
    result = gear_whine("analyze", str(tmp_path / "nothing"), cwd=tmp_path)
    assert_user_error(result, "nothing")


def test_control_start_must_lie_within_the_run(tmp_path: Path) -> None:
    result = gear_whine("simulate", "--duration", "0.3", "--controller", "B", cwd=tmp_path)
    assert_user_error(result, "--control-start 0.5 must be in [0, 0.3) s")


def test_transport_choices_are_the_transports() -> None:
    assert TRANSPORT_CHOICES == TRANSPORTS  # kept literal in cli/main.py: --help loads no numba


def test_the_signal_choices_are_the_analysis_signals() -> None:
    from gear_whine_ros.cli.main import SIGNAL_CHOICES
    from gear_whine_ros.studies import analysis

    assert tuple(label for label, *_ in analysis.SIGNALS) == SIGNAL_CHOICES
