"""ros2 launch gear_whine_ros rig.launch.py controller:=B duration:=2.0 out:=/tmp/rig_b

The graph `gear-whine rig` starts, for a full ROS 2 install: the same processes and
parameter files (gear_whine_ros.graph.plan), each node its own process, or with
compose:=true the plant and its controllers in one (rig_container); by default a
lock-step run of samples transport is (plan.composed_by_default).
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from gear_whine_ros.core.config import qualified_name
from gear_whine_ros.graph.dds_transport import realtime_transport
from gear_whine_ros.graph.plan import (
    CLOCK_REMAP,
    FOXGLOVE,
    FXLMS,
    PID,
    PLANT,
    RECORDER,
    check_namespace,
    files_transport,
    launch_compose,
    parameter_files,
    processes,
)
from launch import LaunchDescription


def _graph(context):
    controller = LaunchConfiguration("controller").perform(context)
    out = Path(LaunchConfiguration("out").perform(context)).resolve()
    namespace = check_namespace(LaunchConfiguration("namespace").perform(context) or "/")
    config = Path(get_package_share_directory("gear_whine_ros")) / "config"
    files = [str(p) for p in parameter_files(controller, config)]
    mode = LaunchConfiguration("mode").perform(context)
    # In real time the controllers take the machine's help too (core/realtime_setup.py).
    realtime = {"realtime": True} if mode == "realtime" else {}
    # ... and loopback UDP instead of shared memory (graph/dds_transport.py).
    env = realtime_transport(os.environ) if realtime else {}
    overrides = {
        PLANT.name: {"mode": mode,
                       "duration": float(LaunchConfiguration("duration").perform(context))},
        RECORDER.name: {"output": str(out / "bag")},
        FXLMS.name: {"autostart": True, **realtime},  # a managed node: to active at start
        PID.name: dict(realtime),
    }
    port = LaunchConfiguration("foxglove").perform(context)
    if port:
        overrides[FOXGLOVE.name] = {"port": int(port)}
    shared = {}  # every node's: the transport must be the graph's
    for name in ("transport", "block_size"):
        value = LaunchConfiguration(name).perform(context)
        if value:
            shared[name] = int(value) if name == "block_size" else value
    # The transport of the run: the argument's, else the files' (rig.yaml names one).
    chosen = shared.get("transport") or files_transport(tuple(Path(f) for f in files),
                                                        namespace)
    compose = launch_compose(LaunchConfiguration("compose").perform(context), chosen, mode)
    launched = []
    for proc in processes(controller, foxglove=bool(port), compose=compose):
        # A container's nodes each read their own sections of the files; the overrides
        # of its plant go to every node in it, and the others ignore what they lack.
        names = {spec.name: overrides.get(spec.name, {}) for spec in proc.members}
        merged = {k: v for values in names.values() for k, v in values.items()} | shared
        single = len(proc.members) == 1
        # The same --ros-args as graph.ros_arguments: the namespace, and /clock in it.
        moved = namespace != "/"
        node = Node(package="gear_whine_ros", executable=proc.name,
                    name=proc.name if single else None, arguments=list(proc.arguments),
                    namespace=namespace if moved else None,
                    remappings=[CLOCK_REMAP] if moved else None,
                    output="screen", parameters=[*files, merged], additional_env=env)
        launched.append(node)
        if PLANT in proc.members:
            # The run ends with the plant (its duration, or an error): launch then stops
            # the rest with SIGINT, the recorder finalising its bag, as gear-whine rig does.
            launched.append(RegisterEventHandler(OnProcessExit(
                target_action=node, on_exit=[EmitEvent(event=Shutdown(
                    reason=f"{qualified_name(namespace, PLANT.name)} ended"))])))
    return launched


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="B",
                              description="none, A, B, C or D"),
        DeclareLaunchArgument("duration", default_value="2.0",
                              description="simulated time [s], then the plant stops"),
        DeclareLaunchArgument("mode", default_value="lockstep",
                              description="lockstep or realtime"),
        DeclareLaunchArgument("out", default_value="rig_run",
                              description="run directory: the bag goes to OUT/bag"),
        DeclareLaunchArgument("transport", default_value="",
                              description="blocks or samples (empty: rig.yaml's)"),
        DeclareLaunchArgument("block_size", default_value="",
                              description="samples per block (empty: rig.yaml's)"),
        DeclareLaunchArgument("namespace", default_value="/",
                              description="ROS 2 namespace of every node and topic, "
                                          "e.g. /rig1"),
        DeclareLaunchArgument("compose", default_value="auto",
                              description="true: the plant and its controllers in one "
                                          "process (rig_container); auto: true in "
                                          "lock-step with samples transport"),
        DeclareLaunchArgument("foxglove", default_value="",
                              description="port of the Foxglove live view on 127.0.0.1 "
                                          "(empty: no live view)"),
        OpaqueFunction(function=_graph),
    ])
