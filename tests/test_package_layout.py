"""The colcon / ``ros2 run`` layout, checked with a real ``colcon build``.

The package source tree is copied into a temporary workspace (``<tmp>/src/gear_whine_ros``)
and built once per module with the colcon of this virtual environment. The checks then
resolve the executable the way ``ros2 run gear_whine_ros gear-whine`` does (ament index
-> ``<prefix>/lib/<package>/<executable>``) and run it with the environment
``. install/setup.sh`` gives, since the ``ros2`` command itself is not installable here
(see docs/graph.md, "ROS 2 package layout").
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.support import ROS_DOMAINS

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "gear_whine_ros"
EXECUTABLE = "gear-whine"
BUILD_TIMEOUT = 300.0  # [s] colcon build (about 2 s on the project's machines)
RUN_TIMEOUT = 60.0  # [s] each installed-program run
REQUIRED_EXEC_DEPENDS = {"rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "rosgraph_msgs"}
# colcon and what colcon-ros needs for an ament_python package; all pinned in requirements.txt
COLCON_MODULES = ("colcon", "colcon_core", "colcon_ros", "colcon_python_setup_py", "catkin_pkg",
                  "ament_index_python")
# Not part of the package source: never copied into the workspace.
TOP_LEVEL_EXCLUDED = {".venv", ".git", "build", "install", "log", "runs", ".pytest_cache",
                      ".ruff_cache", ".mypy_cache"}


@dataclass(frozen=True)
class Workspace:
    root: Path
    source: Path  # <root>/src/gear_whine_ros
    prefix: Path  # <root>/install/gear_whine_ros
    site_packages: Path  # <prefix>/lib/python3.X/site-packages
    build_output: str

    @property
    def executable(self) -> Path:
        return self.prefix / "lib" / PACKAGE / EXECUTABLE

    @property
    def share(self) -> Path:
        return self.prefix / "share" / PACKAGE

    def runtime_env(self) -> dict[str, str]:
        """The environment of `ros2 run` after `. install/setup.sh` in this venv.

        PYTHONPATH is the install's site-packages only (never the repository), and the
        venv prefix is on AMENT_PREFIX_PATH so rclpy's own packages are found as well.
        """
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        env["PYTHONPATH"] = str(self.site_packages)
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(self.prefix), sys.prefix])
        return env


def _ignore(directory: str, names: list[str]) -> set[str]:
    top = Path(directory).resolve() == REPO
    return {
        n for n in names
        if (top and n in TOP_LEVEL_EXCLUDED) or n == "__pycache__" or n.endswith(".egg-info")
    }


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> tuple[int, str]:
    """Run a command we start in its own process group; kill that group on timeout."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"timed out after {timeout:g} s: {' '.join(cmd)}\n--- output ---\n{out}")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, out


def _check_output(cmd: list[str], ws: Workspace, env: dict[str, str] | None = None) -> str:
    rc, out = _run(cmd, ws.root, env or ws.runtime_env(), RUN_TIMEOUT)
    assert rc == 0, f"exit code {rc}: {' '.join(cmd)}\n--- output ---\n{out}"
    return out


def _python(code: str, ws: Workspace) -> str:
    return _check_output([sys.executable, "-c", code], ws)


@pytest.fixture(scope="module")
def ws(tmp_path_factory: pytest.TempPathFactory) -> Workspace:
    """`colcon build` of a copy of the package, once for the whole module."""
    missing = [m for m in COLCON_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        pytest.fail(f"{', '.join(missing)} not importable by {sys.executable}: colcon and "
                    "colcon-ros are pinned dependencies (pip install -r requirements.txt)")
    root = tmp_path_factory.mktemp("colcon_ws")
    source = root / "src" / PACKAGE
    shutil.copytree(REPO, source, ignore=_ignore, symlinks=True)
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH",
                        "COLCON_DEFAULTS_FILE")}
    env["COLCON_HOME"] = str(root / ".colcon_home")  # no user defaults (e.g. symlink-install)
    cmd = [sys.executable, "-m", "colcon", "build", "--base-paths", "src",
           "--event-handlers", "console_direct+"]
    rc, out = _run(cmd, root, env, BUILD_TIMEOUT)
    if rc != 0:
        logs = "".join(f"\n--- {p} ---\n{p.read_text(errors='replace')}"
                       for p in sorted((root / "log").glob("latest_build/*/stdout_stderr.log")))
        pytest.fail(f"colcon build failed (exit code {rc}) in {root}\n--- output ---\n{out}{logs}")
    prefix = root / "install" / PACKAGE
    site = sorted(prefix.glob("lib/python3*/site-packages"))
    assert len(site) == 1, f"expected one site-packages under {prefix}/lib, found {site}\n{out}"
    return Workspace(root, source, prefix, site[0], out)


# -- package.xml (source) ------------------------------------------------------------------
def test_package_xml_manifest() -> None:
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    assert [e.text for e in root.iterfind("export/build_type")] == ["ament_python"]
    exec_depends = {e.text for e in root.iterfind("exec_depend")}
    assert exec_depends >= REQUIRED_EXEC_DEPENDS, REQUIRED_EXEC_DEPENDS - exec_depends

    from catkin_pkg.package import parse_package  # what colcon-ros reads the manifest with

    pkg = parse_package(str(REPO / "package.xml"))  # validates (raises on an invalid manifest)
    assert pkg.package_format == 3 and pkg.get_build_type() == "ament_python"


# -- what colcon installed -----------------------------------------------------------------
def test_built_as_ament_python(ws: Workspace) -> None:
    # colcon-ros adds the ament_prefix_path hook only for ament packages: without it
    # (plain "python" build type) `. install/setup.sh` would not make ros2 run find us.
    assert (ws.share / "hook" / "ament_prefix_path.dsv").is_file(), ws.build_output
    assert (ws.share / "hook" / "pythonpath.dsv").is_file(), ws.build_output
    assert (ws.prefix / "share" / "colcon-core" / "packages" / PACKAGE).is_file()


def test_executable_installed(ws: Workspace) -> None:
    exe = ws.executable
    assert exe.is_file(), f"{exe} missing; lib/{PACKAGE} holds " \
        f"{sorted(p.name for p in exe.parent.glob('*')) if exe.parent.is_dir() else 'nothing'}"
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    shebang = exe.read_text().splitlines()[0]
    assert shebang.startswith("#!"), shebang
    # The interpreter that ran colcon (this venv's), so rclpy and numpy are importable.
    assert Path(shebang[2:].strip()).parent.resolve() == Path(sys.executable).parent.resolve()


def test_ament_index_marker_installed(ws: Workspace) -> None:
    marker = ws.prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file()


def test_package_xml_installed(ws: Workspace) -> None:
    installed = ws.share / "package.xml"
    assert installed.is_file()
    assert installed.read_bytes() == (REPO / "package.xml").read_bytes()


def test_config_files_installed(ws: Workspace) -> None:
    source = ws.source / "config"
    installed = ws.share / "config"
    src_files = {p.relative_to(source): p for p in source.rglob("*") if p.is_file()} \
        if source.is_dir() else {}
    assert src_files, (
        f"no config files to install: {REPO / 'config'} is empty or missing (setup.py installs "
        "glob('config/*'); physics/parameters.py documents config/rig.yaml). Add the "
        "parameter file(s) so `--params-file $(ros2 pkg prefix ...)/share/...` works."
    )
    assert installed.is_dir()
    inst_files = {p.relative_to(installed): p for p in installed.rglob("*") if p.is_file()}
    assert set(inst_files) == set(src_files)
    for rel, path in src_files.items():
        assert inst_files[rel].read_bytes() == path.read_bytes(), rel
    # Every installed parameter file is accepted by the installed CLI (it loads the
    # plant_node and pid_node sections and validates every value).
    for rel, path in inst_files.items():
        if path.suffix in (".yaml", ".yml"):
            out = _check_output([str(ws.executable), "stiffness", "--config", str(path),
                                 "--out", str(ws.root / f"{rel.stem}_stiffness.csv"),
                                 "--points", "8"], ws)
            assert out.startswith("wrote 8 rows"), out


def test_only_the_package_is_installed(ws: Workspace) -> None:
    top = {p.name for p in ws.site_packages.iterdir()}
    assert PACKAGE in top
    assert not top & {"tests", "bench", "scripts"}, top
    assert (ws.site_packages / PACKAGE / "py.typed").is_file()  # package_data


# -- the environment of `. install/setup.sh` and `ros2 run` --------------------------------
def test_setup_sh_sets_the_paths_the_checks_use(ws: Workspace) -> None:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    out = _check_output(
        ["sh", "-c", '. ./install/setup.sh && printf "%s\\n%s\\n" "$PYTHONPATH" '
                     '"$AMENT_PREFIX_PATH"'], ws, env)
    pythonpath, ament_prefix_path = out.splitlines()[-2:]
    assert str(ws.site_packages) in pythonpath.split(os.pathsep), out
    assert str(ws.prefix) in ament_prefix_path.split(os.pathsep), out


def test_ros2_run_resolves_and_runs_the_executable(ws: Workspace) -> None:
    # What ros2run.api.get_executable_path does: ament index prefix -> lib/<pkg>/<exe>.
    resolved = json.loads(_python(
        "import json\n"
        "from ament_index_python.packages import get_package_prefix, "
        "get_package_share_directory\n"
        f"print(json.dumps({{'prefix': get_package_prefix({PACKAGE!r}),"
        f" 'share': get_package_share_directory({PACKAGE!r}),"
        " 'rclpy': get_package_prefix('rclpy')}))\n", ws).splitlines()[-1])
    assert Path(resolved["prefix"]) == ws.prefix
    assert Path(resolved["share"]) == ws.share
    assert Path(resolved["rclpy"]).resolve() == Path(sys.prefix).resolve()

    exe = os.path.join(resolved["prefix"], "lib", PACKAGE, EXECUTABLE)
    assert os.path.isfile(exe) and os.access(exe, os.X_OK)
    version = ET.parse(REPO / "package.xml").getroot().findtext("version")
    assert _check_output([exe, "--version"], ws).strip() == f"{EXECUTABLE} {version}"
    table = _check_output([exe, "params"], ws)
    assert table.startswith("| parameter |"), table[:500]
    assert "| `time_step` |" in table and "| `load_torque` |" in table


def test_installed_script_imports_the_installed_package(ws: Workspace) -> None:
    site = ws.site_packages.resolve()
    plain = Path(_python(f"import {PACKAGE}; print({PACKAGE}.__file__)", ws).splitlines()[-1])
    assert plain.resolve().is_relative_to(site), f"{plain} is not from {site}"

    # Run the installed script itself (sys.path[0] = its directory, as when executed) and
    # report which files its entry point actually imported.
    code = (
        "import json, runpy, sys\n"
        f"exe = {str(ws.executable)!r}\n"
        "sys.path[0] = exe.rsplit('/', 1)[0]\n"
        f"sys.argv = [exe, '--version']\n"
        "try:\n"
        "    runpy.run_path(exe, run_name='__main__')\n"
        "except SystemExit as e:\n"
        "    assert e.code in (0, None), e.code\n"
        f"print(json.dumps([sys.modules[m].__file__ for m in ({PACKAGE!r}, "
        f"'{PACKAGE}.cli')]))\n"
    )
    for path in json.loads(_python(code, ws).splitlines()[-1]):
        assert Path(path).resolve().is_relative_to(site), f"{path} is not from {site}"


def test_node_executables_installed_and_run(ws: Workspace) -> None:
    # ros2 run gear_whine_ros pid_node --ros-args -p kp:=-1.0: resolved like the CLI above,
    # it starts, validates its parameters and refuses the bad one in one line.
    exe = ws.prefix / "lib" / PACKAGE / "pid_node"
    assert exe.is_file() and os.access(exe, os.X_OK)
    env = {**ws.runtime_env(), "ROS_DOMAIN_ID": "173"}
    result = subprocess.run([str(exe), "--ros-args", "-p", "kp:=-1.0"], capture_output=True,
                            text=True, timeout=60, env=env, check=False)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().startswith("pid_node: error:"), result.stderr
    assert "Traceback" not in result.stderr


# -- the nodes: ros2 run gear_whine_ros <node> ---------------------------------------------
NODE_EXECUTABLES = ("recorder_node", "pid_node", "fxlms_node", "plant_node")  # start order
TOOL_EXECUTABLES = ("replay_node", "foxglove_node", "rig_container")  # beside the nodes
GRAPH_DOMAIN = ROS_DOMAINS.new()


def test_node_executables_resolve_through_the_ament_index(ws: Workspace) -> None:
    code = ("import json; from ament_index_python.packages import get_package_prefix; "
            f"print(json.dumps(get_package_prefix({PACKAGE!r})))")
    prefix = Path(json.loads(_python(code, ws)))
    for name in (*NODE_EXECUTABLES, *TOOL_EXECUTABLES):
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    assert (ws.share / "launch" / "rig.launch.py").is_file()
    assert (ws.share / "config" / "can" / "odrive_cansimple.dbc").is_file()  # the frames


def test_installed_replay_node_runs_and_refuses_a_missing_bag(ws: Workspace,
                                                              tmp_path: Path) -> None:
    exe = ws.prefix / "lib" / PACKAGE / "replay_node"
    result = subprocess.run([str(exe), "--ros-args", "-p", f"bag:={tmp_path / 'absent'}"],
                            capture_output=True, text=True, timeout=RUN_TIMEOUT, check=False,
                            env={**os.environ, "ROS_DOMAIN_ID": str(GRAPH_DOMAIN)})
    assert result.returncode == 2
    assert result.stderr.strip() == f"replay_node: error: bag not found: {tmp_path / 'absent'}"


def test_installed_nodes_run_as_a_graph_with_the_installed_parameter_files(
        ws: Workspace, tmp_path: Path) -> None:
    """Every installed node runs (--ros-args --params-file ...): a 0.05 s lock-step graph."""
    config = ws.share / "config"
    override = tmp_path / "short.yaml"
    override.write_text("plant_node:\n  ros__parameters:\n    duration: 0.05\n"
                        f"recorder_node:\n  ros__parameters:\n    output: {tmp_path / 'bag'}\n")
    args = ["--ros-args", "--params-file", str(config / "rig.yaml"), "--params-file",
            str(config / "controller_B.yaml"), "--params-file", str(override)]
    env = {**ws.runtime_env(), "ROS_DOMAIN_ID": str(GRAPH_DOMAIN),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    procs = {}
    try:
        for name in NODE_EXECUTABLES:
            procs[name] = subprocess.Popen(
                [str(ws.prefix / "lib" / PACKAGE / name), *args], cwd=tmp_path, env=env,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        plant_out, _ = procs["plant_node"].communicate(timeout=RUN_TIMEOUT)
        assert procs["plant_node"].returncode == 0, plant_out
        assert "500 ticks" in plant_out, plant_out
        outputs = {}
        for name in ("recorder_node", "pid_node", "fxlms_node"):
            procs[name].send_signal(signal.SIGINT)  # our own child, by its PID
            outputs[name], _ = procs[name].communicate(timeout=RUN_TIMEOUT)
            assert procs[name].returncode == 0, outputs[name]
        assert "/rig/encoder 500" in outputs["recorder_node"], outputs["recorder_node"]
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
