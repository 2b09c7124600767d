"""`gear-whine rig`: the node graph as separate processes, recorded, stopped, analysed.

What `ros2 launch gear_whine_ros rig.launch.py` does on a full ROS 2 install, for
machines without the ros2 command line: the nodes of `graph.plan.nodes(controller)` start
as their own processes with the shipped parameter files plus an overrides file written
into the run directory (so the directory says exactly what ran). The plant stops
itself after the duration, once the recorder holds every tick; then the recorder is
stopped (it finalises the bag), then the controllers. Every stop is SIGINT, then
SIGTERM, then SIGKILL, each after a grace period, and only to the processes started
here, by PID.

Run directory: bag/ (rosbag2, MCAP), overrides.yaml, plant_summary.json, logs/<node>.log,
and the analysis' figures.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
import yaml

from gear_whine_ros.core.config import qualified_name
from gear_whine_ros.core.errors import GraphError, InputFileError, ParameterError
from gear_whine_ros.graph.dds_transport import realtime_transport
from gear_whine_ros.graph.plan import (
    GraphSetup,
    Process,
    check_namespace,
    composed_by_default,
    load_graph_parameters,
    parameter_files,
    processes,
    ros_arguments,
    validate,
)

STOP_GRACE = {"recorder_node": 15.0}  # [s] before escalating; the recorder drains first
DEFAULT_GRACE = 5.0  # [s]
KILL_WAIT = 5.0  # [s] after SIGKILL
POLL = 0.05  # [s]
SLOWEST_LOCKSTEP = 0.01  # [x real time] below this a lock-step run is taken as hung


@dataclass
class NodeProcess:
    spec: Process
    process: subprocess.Popen
    log_path: Path
    reader: threading.Thread
    cpu_s: float = float("nan")  # user + system CPU time, read before it is stopped
    exit_code: int | None = None


@dataclass
class RigRun:
    """What a rig run left: where, what ran, how it went."""

    out: Path
    controller: str
    setup: GraphSetup
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    cpu_s: dict[str, float] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def bag(self) -> Path:
        return self.out / "bag"


def _overrides(out: Path, mode: str, duration: float, rate: float | None,
               foxglove: int | None = None, transport: str | None = None,
               block_size: int | None = None, namespace: str = "/",
               profiles: dict[str, str] | None = None, weight_map: str | None = None) -> dict:
    plant = {"mode": mode, "duration": float(duration),
             "summary_file": str((out / "plant_summary.json").resolve())}
    # The FxLMS is a managed node: brought to active at start (a CAN drive enabled). In
    # real time the controllers take the machine's help too (core/realtime_setup.py).
    realtime = {"realtime": True} if mode == "realtime" else {}
    sections = {"plant_node": plant,
                "recorder_node": {"output": str((out / "bag").resolve())},
                "fxlms_node": {"autostart": True, **realtime}, "pid_node": dict(realtime)}
    if foxglove is not None:
        sections["foxglove_node"] = {"port": int(foxglove)}
    shared = {"sensor_rate": None if rate is None else float(rate), "transport": transport,
              "block_size": block_size}
    for key, value in shared.items():  # a node's own section wins over rig.yaml's wildcard
        if value is not None:
            for name in ("plant_node", "pid_node", "fxlms_node", "recorder_node"):
                sections.setdefault(name, {})[key] = value
    for key, value in (profiles or {}).items():  # the rig's nodes (not the recorder)
        for name in ("plant_node", "pid_node", "fxlms_node"):
            sections.setdefault(name, {})[key] = value
    if weight_map is not None:
        sections["fxlms_node"]["weight_map"] = str(Path(weight_map).resolve())
    # Fully qualified: rcl applies a section named plant_node to /plant_node only.
    return {qualified_name(namespace, name): {"ros__parameters": values}
            for name, values in sections.items()}


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process (Linux /proc), nan elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def _pump(stream: IO[str], log: IO[str], prefix: str, echo: bool) -> None:
    """Copy a node's output to its log file and, prefixed, to the terminal."""
    with log:
        for line in stream:
            log.write(line)
            log.flush()
            if echo:
                print(f"{prefix}{line}", end="", flush=True)


def _start(spec: Process, files: list[Path], env: dict[str, str], logs: Path,
           echo: bool, namespace: str = "/") -> NodeProcess:
    cmd = [sys.executable, "-m", spec.module, *spec.arguments, "--ros-args",
           *ros_arguments(namespace)]
    for path in files:
        cmd += ["--params-file", str(path)]
    try:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                                bufsize=1, start_new_session=True)  # a Ctrl-C reaches us
    except OSError as exc:  # e.g. an interpreter this user may not run
        raise GraphError(f"cannot start {spec.name}: {exc.strerror}: {exc.filename}") from None
    for member in spec.members:  # for users and tests to watch (a container's for each)
        (logs / f"{member.name}.pid").write_text(f"{proc.pid}\n")
    log_path = logs / f"{spec.name}.log"
    reader = threading.Thread(target=_pump, daemon=True,
                              args=(proc.stdout, log_path.open("w"), f"[{spec.name}] ", echo))
    reader.start()
    return NodeProcess(spec, proc, log_path, reader)


def _names(node: NodeProcess) -> tuple[str, ...]:
    """The nodes a process runs."""
    return tuple(m.name for m in node.spec.members)


def _stop(node: NodeProcess) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each after a grace period; bounded."""
    proc = node.process
    if proc.poll() is None:
        node.cpu_s = _cpu_seconds(proc.pid)
    grace = STOP_GRACE.get(node.spec.name, DEFAULT_GRACE)
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, DEFAULT_GRACE),
                      (signal.SIGKILL, KILL_WAIT)):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)  # our own child, by its PID
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    node.exit_code = proc.poll()
    node.reader.join(timeout=2.0)
    if proc.stdout is not None:
        proc.stdout.close()


def _environment(domain_id: int | None, realtime: bool = False) -> dict[str, str]:
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_DOMAIN_ID", "0")
    if realtime:  # loopback UDP, no shared memory (graph/dds_transport.py)
        env.update(realtime_transport(env))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # loopback only
    env["PYTHONUNBUFFERED"] = "1"
    return env


def prepare(controller: str, duration: float, out: Path, mode: str = "lockstep",
            rate: float | None = None, params: Path | None = None,
            foxglove: int | None = None, transport: str | None = None,
            block_size: int | None = None, namespace: str = "/",
            profiles: dict[str, str] | None = None, weight_map: str | None = None
            ) -> tuple[list[Path], GraphSetup]:
    """Check everything and write overrides.yaml; nothing is started yet.

    foxglove: the live view's port (None: no live view); one in use is refused here,
    not after a run has started without its view.
    """
    if foxglove is not None:
        from gear_whine_ros.rig.foxglove_bridge import check_port_free  # loads the Foxglove SDK

        check_port_free(foxglove)
    if not duration > 0:
        raise ParameterError(f"--duration {duration!r} must be > 0 s")
    check_namespace(namespace)
    out = Path(out)
    if out.exists():
        raise InputFileError(f"--out {out}: exists already (a run is never overwritten)")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputFileError(f"--out {out}: parent directory does not exist")
    files = list(parameter_files(controller))
    if params is not None:
        files.append(Path(params))
    overrides = _overrides(out, mode, duration, rate, foxglove, transport, block_size,
                           namespace, profiles, weight_map)
    out.mkdir()
    (out / "logs").mkdir()
    override_file = out / "overrides.yaml"
    override_file.write_text("# written by gear-whine rig: applied after the files before it\n"
                             + yaml.safe_dump(overrides, sort_keys=False))
    files.append(override_file)
    try:
        setup = validate(controller, load_graph_parameters(tuple(files), namespace))
    except Exception:
        for path in (override_file, out / "logs"):
            path.unlink() if path.is_file() else path.rmdir()
        out.rmdir()
        raise
    _check_table(setup)
    return files, setup


def _check_table(setup: GraphSetup) -> None:
    """The FxLMS's table against the rig, before anything starts: it must cover the
    orders over the speed profile's range (an error), and it should hold the plant's
    inverter, whose delay and current loop are part of the secondary path (a warning)."""
    if setup.fxlms is None:
        return
    from gear_whine_ros.control.secondary_path import load_secondary_path
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.offline.identification import inverter_mismatch

    table = (setup.fxlms_options.get("secondary_path")
             or secondary_path_file(setup.fxlms.error_signal, setup.transport.blocks))
    lo, hi = setup.rig.profiles.speed.range
    orders = np.array(setup.fxlms.harmonics, dtype=float)
    path = load_secondary_path(table)
    if (gap := path.missing(np.concatenate([orders * lo, orders * hi]))):
        raise InputFileError(
            f"secondary path {table}: covers {path.frequency[0]:g}-{path.frequency[-1]:g} "
            f"Hz; the speed profile reaches mesh {lo:g}-{hi:g} Hz, whose orders need "
            f"{', '.join(f'{f:g}' for f in gap)} Hz")
    if (message := inverter_mismatch(str(table), setup.inverter)) is not None:
        warnings.warn(message, stacklevel=3)
    if setup.fxlms_options.get("weight_map"):
        from gear_whine_ros.control.weight_map import load_weight_map

        load_weight_map(setup.fxlms_options["weight_map"]).require(
            setup.fxlms.error_signal, setup.fxlms.harmonics, (lo, hi))


def run_rig(controller: str, duration: float, out: Path, mode: str = "lockstep",
            rate: float | None = None, params: Path | None = None,
            domain_id: int | None = None, echo: bool = True,
            foxglove: int | None = None, transport: str | None = None,
            block_size: int | None = None, compose: bool | None = None,
            namespace: str = "/", profiles: dict[str, str] | None = None,
            weight_map: str | None = None) -> RigRun:
    """Start the graph, wait for the plant to finish, stop the rest; see the module doc.

    foxglove: a port to run the live view (foxglove_node) on as well; None: without.
    transport, block_size: None keeps the parameter files' (transport.py).
    compose: the plant and its controllers in one process (rig_container); None: as
    plan.composed_by_default says for the transport and mode.
    namespace: every node's (and so every topic's) ROS 2 namespace; "/" is the root.
    """
    out = Path(out)
    files, setup = prepare(controller, duration, out, mode, rate, params, foxglove,
                           transport, block_size, namespace, profiles, weight_map)
    if compose is None:
        compose = composed_by_default(setup.transport.transport, mode)
    env = _environment(domain_id, realtime=mode == "realtime")
    run = RigRun(out, controller, setup)
    slowest = SLOWEST_LOCKSTEP if mode == "lockstep" else 0.5
    limit = setup.plant.startup_timeout + 30.0 + duration / slowest
    started: list[NodeProcess] = []
    start = time.monotonic()
    try:
        for spec in processes(controller, foxglove=foxglove is not None, compose=compose):
            started.append(_start(spec, files, env, out / "logs", echo, namespace))
        plant = started[-1]
        while plant.process.poll() is None:
            early = [n for n in started[:-1] if n.process.poll() is not None]
            recorder_gone = any(n.spec.name == "recorder_node" for n in early)
            if recorder_gone or time.monotonic() - start > limit:
                why = ("recorder_node exited" if recorder_gone
                       else f"no end after {limit:.0f} s")
                raise GraphError(f"stopping the rig: {why} (logs in {out / 'logs'})")
            time.sleep(POLL)
    finally:
        # The plant first (if still running), then the recorder, then the controllers.
        order = [started[-1]] if started and "plant_node" in _names(started[-1]) else []
        order += [n for n in started if n.spec.name == "recorder_node"]
        order += [n for n in started if n not in order]
        for node in order:
            _stop(node)
        run.wall_s = time.monotonic() - start
        run.exit_codes = {m: n.exit_code for n in started for m in _names(n)}
        run.cpu_s = {n.spec.name: n.cpu_s for n in started}
    summary_path = out / "plant_summary.json"
    if summary_path.is_file():
        run.summary = json.loads(summary_path.read_text())
    return run
