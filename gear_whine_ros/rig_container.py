"""rig_container: several of the rig's nodes in one process, on one executor.

    ros2 run gear_whine_ros rig_container plant_node pid_node fxlms_node --ros-args ...

What a ROS 2 component container does for C++ nodes: the nodes stay the same nodes
(their names, parameters, topics), but their messages to each other no longer cross
process boundaries, so no process has to be woken for each one. In lock-step, where
the plant waits for every answer, that is most of a tick's time on two cores
(measured by bench/graph.py). The plant, if among them, drives the loop; its spin
serves every node's callbacks. The nodes share the process's fate: a killed container
takes all of them.
"""

from __future__ import annotations

import importlib
import sys

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.graph.plan import ALL_NODES
from gear_whine_ros.ros.runtime import EXIT_USAGE, run_nodes

# The node classes each node module defines.
CLASSES = {"plant_node": "PlantNode", "pid_node": "PidNode", "fxlms_node": "FxlmsNode"}
NAME = "rig_container"


def makers(names: list[str]) -> list:
    """The node factories of the named nodes, in order."""
    unknown = [n for n in names if n not in CLASSES]
    if not names or unknown or len(set(names)) != len(names):
        raise ParameterError(f"rig_container: name distinct nodes of {', '.join(CLASSES)} "
                             f"(got {' '.join(names) or 'none'})")
    modules = {spec.name: spec.module for spec in ALL_NODES}
    return [getattr(importlib.import_module(modules[n]), CLASSES[n]) for n in names]


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else list(args)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    try:
        factories = makers(argv[:split])
    except ParameterError as exc:
        print(f"{NAME}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    return run_nodes(factories, NAME, argv[split:] if args is not None else None)


if __name__ == "__main__":
    sys.exit(main())
