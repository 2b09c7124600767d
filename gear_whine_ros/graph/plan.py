"""The rig's node graph: which nodes, in which order, with which parameter files.

The one source of truth for `gear-whine rig` (separate processes) and for
`launch/rig.launch.py` (ros2 launch): both take the node list and the parameter files
from here. ROS-free: names, modules and paths only; the parameter classes (which bring
numba) are imported only to check parameters, so loading the launch file compiles
nothing.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gear_whine_ros.core.config import (
    ROS_PARAMETERS,
    load_parameter_files,
    namespace_error,
    parse_parameter_files,
    qualified_name,
)
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.resources import config_dir

if TYPE_CHECKING:
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.control.pid import PidGains
    from gear_whine_ros.physics.inverter import InverterParameters
    from gear_whine_ros.physics.parameters import RigParameters
    from gear_whine_ros.physics.sensors import SensorParameters
    from gear_whine_ros.rig.plant_options import PlantOptions
    from gear_whine_ros.rig.transport import Transport

# none and control.fxlms.CONTROLLERS' keys (literal here: see the module docstring).
CONTROLLER_SETUPS = ("none", "A", "B", "C", "D")

RIG, TRANSPORT = "physics.parameters:RigParameters", "rig.transport:Transport"


@cache
def _fields(source: str) -> frozenset[str]:
    """The field names of a parameter class named "module:Class" (in gear_whine_ros)."""
    module, name = source.split(":")
    cls = getattr(importlib.import_module(f"gear_whine_ros.{module}"), name)
    return frozenset(f.name for f in dataclasses.fields(cls))


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: its executable (= node name) and Python module."""

    name: str
    module: str
    own: frozenset[str] = frozenset()  # parameters of its own, beyond the classes'
    classes: tuple[str, ...] = ()  # parameter classes it declares, "module:Class"
    prefixed: tuple[tuple[str, str], ...] = field(default=())  # (prefix, class)

    @property
    def parameters(self) -> frozenset[str]:
        """The parameters it declares beyond use_sim_time (to check parameter files)."""
        names = set(self.own)
        for source in self.classes:
            names |= _fields(source)
        for prefix, source in self.prefixed:
            names |= {prefix + n for n in _fields(source)}
        return frozenset(names)


FXLMS_NODE_OPTIONS = "rig.fxlms_options:FxlmsNodeOptions"
RECORDER = NodeSpec("recorder_node", "gear_whine_ros.recorder_node",
                    classes=("rig.recorder_options:RecorderOptions", TRANSPORT))
REALTIME = "rig.realtime_options:RealtimeOptions"
PID = NodeSpec("pid_node", "gear_whine_ros.pid_node",
               classes=(RIG, "control.pid:PidGains", TRANSPORT, REALTIME))
FXLMS = NodeSpec("fxlms_node", "gear_whine_ros.fxlms_node",
                 classes=(RIG, "control.fxlms:FxlmsConfig", TRANSPORT, FXLMS_NODE_OPTIONS,
                          REALTIME),
                 prefixed=(("drive.", "drive.drive_options:DriveOptions"),))
PLANT = NodeSpec("plant_node", "gear_whine_ros.plant_node",
                 classes=(RIG, "rig.plant_options:PlantOptions", TRANSPORT,
                          "physics.sensors:SensorParameters",
                          "physics.inverter:InverterParameters"))
# The optional live view; its parameters are foxglove_bridge.FoxgloveOptions' fields,
# spelled out so that reading the graph does not load the Foxglove SDK.
FOXGLOVE = NodeSpec("foxglove_node", "gear_whine_ros.foxglove_node",
                    frozenset({"port", "max_rate"}))
ALL_NODES = (RECORDER, PID, FXLMS, PLANT, FOXGLOVE)
NODE_NAMES = tuple(n.name for n in ALL_NODES)


def nodes(controller: str, foxglove: bool = False) -> tuple[NodeSpec, ...]:
    """The nodes of a controller setup, in start order (the plant last: it waits for all).

    foxglove: add the live view (foxglove_node), started before the plant so that it
    sees the run from its first tick.
    """
    _check_setup(controller)
    return (RECORDER, PID, *((FXLMS,) if controller != "none" else ()),
            *((FOXGLOVE,) if foxglove else ()), PLANT)


@dataclass(frozen=True)
class Process:
    """A process of the graph: one node, or a container of several (rig_container)."""

    name: str  # the node's name, or the container's
    module: str
    members: tuple[NodeSpec, ...]

    @property
    def arguments(self) -> tuple[str, ...]:
        """What goes before --ros-args: the container's node names."""
        return tuple(m.name for m in self.members) if len(self.members) > 1 else ()


CONTAINER = "rig_container"
COMPOSABLE = frozenset({"plant_node", "pid_node", "fxlms_node"})


def composed_by_default(transport: str, mode: str) -> bool:
    """Whether a graph runs its plant and controllers in one process (rig_container) when
    the user does not say: in lock-step with samples transport. A lock-step tick there is
    three DDS hops, each a process to wake (0.2x real time at 10 kHz as processes, 0.5-0.7x
    composed, docs/graph.md). Blocks keep a process per node (1.8-2.9x as processes),
    and so does real time: each node there has its own priority and CPU, and a controller
    that dies leaves the plant to fade its ripple."""
    return transport == "samples" and mode == "lockstep"


def files_transport(files: tuple[Path, ...], namespace: str = "/") -> str:
    """The transport these parameter files give the plant (rig.yaml names one), read
    without the parameter classes, so the launch file compiles nothing."""
    params = load_parameter_files(files, NODE_NAMES, None, check_namespace(namespace))
    return params[PLANT.name]["transport"]


def launch_compose(value: str, transport: str, mode: str) -> bool:
    """The launch file's `compose:=`: true, false, or auto (composed_by_default)."""
    choice = value.strip().lower()
    if choice not in ("true", "false", "auto"):
        raise ParameterError(f"compose:={value!r}: true, false or auto")
    return composed_by_default(transport, mode) if choice == "auto" else choice == "true"


def processes(controller: str, foxglove: bool = False,
              compose: bool = False) -> tuple[Process, ...]:
    """The processes of a setup in start order. compose: the plant and its controllers in
    one container process (the recorder and the live view stay on their own)."""
    specs = nodes(controller, foxglove)
    if not compose:
        return tuple(Process(s.name, s.module, (s,)) for s in specs)
    alone = tuple(Process(s.name, s.module, (s,)) for s in specs if s.name not in COMPOSABLE)
    together = tuple(s for s in specs if s.name in COMPOSABLE)
    return (*alone, Process(CONTAINER, "gear_whine_ros.rig_container", together))


# rclpy's time source listens on the absolute /clock: each rig of a namespace publishes
# and takes its own (NS/clock), or two rigs in one domain would share a simulated time.
CLOCK_REMAP = ("/clock", "clock")


def check_namespace(namespace: str) -> str:
    """The namespace, or a ParameterError saying why it is not one (rmw's rules)."""
    reason = ("must be a string" if not isinstance(namespace, str)
              else "must be absolute (start with '/')" if not namespace.startswith("/")
              else namespace_error(namespace))
    if reason:
        raise ParameterError(f"namespace {namespace!r} is not a ROS 2 namespace: {reason}")
    return namespace


def ros_arguments(namespace: str = "/") -> tuple[str, ...]:
    """The --ros-args that put a node into the rig's namespace (none for the root)."""
    if check_namespace(namespace) == "/":
        return ()
    return ("-r", f"__ns:={namespace}", "-r", ":=".join(CLOCK_REMAP))


def parameter_files(controller: str, directory: Path | None = None) -> tuple[Path, ...]:
    """The shipped parameter files of a setup: the rig's, then the controller's."""
    _check_setup(controller)
    d = directory or config_dir()
    return d / "rig.yaml", d / f"controller_{controller}.yaml"


def _check_setup(controller: str) -> None:
    if controller not in CONTROLLER_SETUPS:
        raise ParameterError(f"controller {controller!r} is not one of "
                             f"{', '.join(CONTROLLER_SETUPS)}")


def load_graph_parameters(files: tuple[Path, ...],
                          namespace: str = "/") -> dict[str, dict[str, Any]]:
    """What rcl gives each node of the graph in `namespace` from these files, given in
    this order (config.load_parameter_files); a parameter a node's own section names
    that the node does not declare is an error naming the file."""
    known = {n.name: set(n.parameters) for n in ALL_NODES}
    params = load_parameter_files(files, NODE_NAMES, known, check_namespace(namespace))
    for section in parse_parameter_files(files):
        if "*" in section.name:  # wildcards: checked against every node they apply to
            continue
        for spec in ALL_NODES:
            if not section.applies_to(qualified_name(namespace, spec.name)):
                continue
            unknown = [p for p in section.parameters
                       if p.name not in spec.parameters | ROS_PARAMETERS]
            if unknown:
                raise ParameterError(
                    f"parameter file {unknown[0].origin}: unknown parameter "
                    f"{', '.join(repr(p.name) for p in unknown)} of node {spec.name}")
    return params


def _pick(values: Mapping[str, Any], cls: type) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in values.items() if k in names}


@dataclass(frozen=True)
class GraphSetup:
    """The validated parameters of a graph run (what each node will construct)."""

    rig: RigParameters
    plant: PlantOptions
    transport: Transport
    gains: PidGains
    fxlms: FxlmsConfig | None
    fxlms_options: dict[str, Any]
    sensors: SensorParameters
    inverter: InverterParameters


def validate(controller: str, params: dict[str, dict[str, Any]]) -> GraphSetup:
    """Build every node's parameter objects, so a bad value fails before any node starts."""
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.control.pid import PidGains, check_loop_rate
    from gear_whine_ros.physics.inverter import InverterParameters
    from gear_whine_ros.physics.parameters import RigParameters
    from gear_whine_ros.physics.sensors import SensorParameters
    from gear_whine_ros.rig.plant_options import PlantOptions
    from gear_whine_ros.rig.transport import Transport

    plant = params["plant_node"]
    rig = RigParameters.from_mapping(_pick(plant, RigParameters), origin="plant_node")
    transport = Transport.from_mapping(_pick(plant, Transport), origin="plant_node")
    for node in ("pid_node", "fxlms_node", "recorder_node"):
        other = RigParameters.from_mapping(_pick(params[node], RigParameters), origin=node)
        theirs = Transport.from_mapping(_pick(params[node], Transport), origin=node)
        if controller != "none" or node != "fxlms_node":
            differs = sorted(k for k, v in other.as_dict().items() if rig.as_dict()[k] != v
                             and (node != "recorder_node" or k == "sensor_rate"))
            differs += [k for k in ("transport", "block_size")
                        if getattr(theirs, k) != getattr(transport, k)]
            if differs:
                raise ParameterError(f"{node} and plant_node disagree on the parameter(s) "
                                     f"{', '.join(differs)}: put them under '/**'")
    sensors = SensorParameters(**_pick(plant, SensorParameters))
    inverter = InverterParameters(**_pick(plant, InverterParameters))
    options = PlantOptions.from_mapping(_pick(plant, PlantOptions), origin="plant_node")
    options.check_recorder_window(transport.control_block)
    for node, fxlms in (("plant_node", options.fxlms),
                        ("recorder_node", params["recorder_node"].get("fxlms", True))):
        if fxlms != (controller != "none"):
            raise ParameterError(f"{node} parameter 'fxlms' = {fxlms} does not match "
                                 f"controller {controller}")
    gains = PidGains.from_mapping(_pick(params["pid_node"], PidGains), origin="pid_node")
    check_loop_rate(gains, rig.motor_side_inertia, rig.sensor_period * transport.control_block)
    fxlms = None
    if controller != "none":
        values = dict(_pick(params["fxlms_node"], FxlmsConfig))
        if "harmonics" in values:
            values["harmonics"] = tuple(values["harmonics"])
        fxlms = FxlmsConfig(**values)
    extra = {k: v for k, v in params["fxlms_node"].items() if k in _fields(FXLMS_NODE_OPTIONS)}
    return GraphSetup(rig, options, transport, gains, fxlms, extra, sensors, inverter)
