"""What every node's main() shares: QoS profiles from topics.py, the executor, clean exits."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from gear_whine_ros.config import read_yaml_file
from gear_whine_ros.errors import GearWhineError, InputFileError
from gear_whine_ros.topics import TopicSpec

try:  # 3-8x the message rate of the single-threaded executor (platform notes)
    from rclpy.experimental import EventsExecutor
except ImportError:  # older distributions (Humble) have none
    EventsExecutor = None  # type: ignore[assignment, misc]

EXIT_USAGE = 2
SPIN_STEP = 0.1  # [s] longest wait of one spin step: the bound on reacting to a signal


def qos(spec: TopicSpec) -> QoSProfile:
    """The rclpy profile of a topic's documented QoS (topics.py)."""
    q = spec.qos
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if q.reliability == "reliable"
        else ReliabilityPolicy.BEST_EFFORT,
        history=HistoryPolicy.KEEP_LAST if q.history == "keep_last" else HistoryPolicy.KEEP_ALL,
        depth=q.depth,
        durability=DurabilityPolicy.VOLATILE if q.durability == "volatile"
        else DurabilityPolicy.TRANSIENT_LOCAL,
    )


def executor():
    """The EventsExecutor where the distribution has it, else the single-threaded one."""
    return EventsExecutor() if EventsExecutor is not None else SingleThreadedExecutor()


def check_parameter_files(args: Sequence[str]) -> None:
    """Refuse an unreadable or malformed ``--params-file`` before rcl parses it.

    rcl reports a YAML error as a C parser trace ("Error parsing a event near line 3,
    at .../parse.c:776") and prints its own log line first; this says which file and
    line in one sentence instead.
    """
    files = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--params-file"]
    for name in files:
        path = Path(name)
        data = read_yaml_file(path)
        if not isinstance(data, dict) or not all(
                isinstance(v, dict) and isinstance(v.get("ros__parameters"), dict)
                for v in data.values()):
            raise InputFileError(f"parameter file {path}: need node sections, each holding "
                                 "a 'ros__parameters' mapping")


def run_node(make: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """Create the node, spin until SIGINT/SIGTERM or shutdown; a user error is one line, exit 2.

    The node spins in bounded steps with its own signal handlers: measured here, the
    EventsExecutor's spin() ignored SIGINT and SIGTERM and kept a core busy when idle.
    A node with a ``run(spin, stopped)`` method runs its own loop (the plant's ticks).
    """
    stop: list[bool] = []
    previous = {sig: signal.signal(sig, lambda *_: stop.append(True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        check_parameter_files(sys.argv[1:] if args is None else args)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except rclpy_implementation.RCLError as exc:
            raise InputFileError(f"cannot start: {' '.join(str(exc).split())}") from None
        node = make()
        ex = executor()
        ex.add_node(node)

        def spin(timeout: float) -> None:
            ex.spin_once(timeout_sec=max(timeout, 0.0))

        def stopped() -> bool:
            return bool(stop) or not rclpy.ok()

        runner = getattr(node, "run", None)
        if runner is not None:
            return runner(spin, stopped)
        while not stopped():
            spin(SPIN_STEP)
        return 0
    except GearWhineError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        return getattr(exc, "exit_code", EXIT_USAGE)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
