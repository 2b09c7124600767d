"""ros2 launch gear_whine_ros rig.launch.py controller:=B duration:=2.0 out:=/tmp/rig_b

The graph `gear-whine rig` starts, for a full ROS 2 install: the same node list and
parameter files (gear_whine_ros.graph), each node its own process.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from gear_whine_ros.graph import FOXGLOVE, PLANT, RECORDER, nodes, parameter_files
from launch import LaunchDescription


def _graph(context):
    controller = LaunchConfiguration("controller").perform(context)
    out = Path(LaunchConfiguration("out").perform(context)).resolve()
    config = Path(get_package_share_directory("gear_whine_ros")) / "config"
    files = [str(p) for p in parameter_files(controller, config)]
    overrides = {
        PLANT.name: {"mode": LaunchConfiguration("mode").perform(context),
                       "duration": float(LaunchConfiguration("duration").perform(context))},
        RECORDER.name: {"output": str(out / "bag")},
    }
    port = LaunchConfiguration("foxglove").perform(context)
    if port:
        overrides[FOXGLOVE.name] = {"port": int(port)}
    return [Node(package="gear_whine_ros", executable=spec.name, name=spec.name,
                 output="screen", parameters=[*files, overrides.get(spec.name, {})])
            for spec in nodes(controller, foxglove=bool(port))]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="B",
                              description="none, A, B or C"),
        DeclareLaunchArgument("duration", default_value="2.0",
                              description="simulated time [s], then the plant stops"),
        DeclareLaunchArgument("mode", default_value="lockstep",
                              description="lockstep or realtime"),
        DeclareLaunchArgument("out", default_value="rig_run",
                              description="run directory: the bag goes to OUT/bag"),
        DeclareLaunchArgument("foxglove", default_value="",
                              description="port of the Foxglove live view on 127.0.0.1 "
                                          "(empty: no live view)"),
        OpaqueFunction(function=_graph),
    ])
