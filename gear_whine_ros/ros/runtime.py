"""What every node's main() shares: QoS profiles from topics.py, the executor, clean exits."""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from gear_whine_ros.contract.topics import TopicSpec
from gear_whine_ros.core.config import parse_parameter_files
from gear_whine_ros.core.errors import GearWhineError, InputFileError

try:  # 3-8x the message rate of the single-threaded executor (measured on a 2-core VM)
    from rclpy.experimental import EventsExecutor
except ImportError:  # older distributions (Humble) have none
    EventsExecutor = None  # type: ignore[assignment, misc]

EXIT_USAGE = 2
SPIN_STEP = 0.1  # [s] longest wait of one spin step: the bound on reacting to a signal
SHUTDOWN_LIMIT = 15.0  # [s] from the end of a node's work to the end of its process


def qos(spec: TopicSpec, realtime: bool = False) -> QoSProfile:
    """The rclpy profile of a topic's documented QoS (topics.py).

    `realtime`: a reader on the real-time path (the plant's commands, the controllers'
    sensor blocks) reads best effort. Only the latest message counts there, and a
    reliable reader holds every later message back until a lost one is repaired (a
    reliable writer's repair waits for a heartbeat: measured as 0.3 s of stale commands),
    where a best-effort reader takes the next one as it comes. The writers stay reliable,
    so the recorder's reliable readers still get every message."""
    q = spec.qos
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if q.reliability == "reliable" and not realtime
        else ReliabilityPolicy.BEST_EFFORT,
        history=HistoryPolicy.KEEP_LAST if q.history == "keep_last" else HistoryPolicy.KEEP_ALL,
        depth=q.depth,
        durability=DurabilityPolicy.VOLATILE if q.durability == "volatile"
        else DurabilityPolicy.TRANSIENT_LOCAL,
    )


def executor():
    """The EventsExecutor where the distribution has it, else the single-threaded one."""
    return EventsExecutor() if EventsExecutor is not None else SingleThreadedExecutor()


# rcl's flags inside --ros-args that take the next argument as their value (arguments.c)
ROS_VALUE_FLAGS = frozenset({"-p", "--param", "-r", "--remap", "--params-file", "--log-level",
                             "--log-file-name", "--log-config-file", "-e", "--enclave"})


def check_parameter_files(args: Sequence[str]) -> None:
    """Refuse the ``--params-file`` files rcl would refuse, before rcl parses them.

    rcl reports a bad file as a C parser trace ("Error parsing a event near line 3,
    at .../parse.c:776") after a log line of its own; this says which file, why and
    where in one sentence. The files are read as rcl reads them (config.py), in order
    and into one set of sections, so a file is refused exactly when rcl refuses it.
    """
    parse_parameter_files(parameter_file_arguments(args))


def parameter_file_arguments(args: Sequence[str]) -> list[str]:
    """The files of the ``--params-file`` flags rcl takes from `args` (arguments.c).

    Only flags between ``--ros-args`` and ``--`` (or the end) are rcl's; a flag's value
    is never itself a flag.
    """
    files: list[str] = []
    ros, i = False, 0
    while i < len(args):
        arg = args[i]
        if arg == "--ros-args":
            ros = True
        elif ros and arg == "--":
            ros = False
        elif ros and arg in ROS_VALUE_FLAGS:
            if i + 1 == len(args):
                raise InputFileError(f"{arg}: no value follows it")
            if arg == "--params-file":
                files.append(args[i + 1])
            i += 1
        i += 1
    return files


def run_node(make: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """Create the node, spin until SIGINT/SIGTERM or shutdown; a user error is one line, exit 2.

    The node spins in bounded steps with its own signal handlers: measured here, the
    EventsExecutor's spin() ignored SIGINT and SIGTERM and kept a core busy when idle.
    A node with a ``run(spin, stopped)`` method runs its own loop (the plant's ticks).
    Leaving is bounded too: if destroying the node and shutting rclpy and DDS down
    take longer than SHUTDOWN_LIMIT (Fast DDS's teardown can hang after the work is
    done), the process exits anyway with its code, saying so.
    """
    return run_nodes((make,), name, args)


def run_nodes(makers: Sequence[Callable[[], Node]], name: str,
              args: Sequence[str] | None = None) -> int:
    """run_node for several nodes in one process on one executor (a container): the
    one with a ``run`` method drives (its spin serves every node's callbacks)."""
    stop: list[bool] = []

    def handle_signals() -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.append(True))

    handle_signals()
    nodes: list[Node] = []
    code = 0
    try:
        check_parameter_files(sys.argv[1:] if args is None else args)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except rclpy_implementation.RCLError as exc:
            raise InputFileError(f"cannot start: {' '.join(str(exc).split())}") from None
        ex = executor()
        for make in makers:
            nodes.append(make())
            ex.add_node(nodes[-1])

        def spin(timeout: float) -> None:
            ex.spin_once(timeout_sec=max(timeout, 0.0))

        def stopped() -> bool:
            return bool(stop) or not rclpy.ok()

        runner = next((n.run for n in nodes if hasattr(n, "run")), None)
        if runner is not None:
            code = runner(spin, stopped)
        else:
            while not stopped():
                spin(SPIN_STEP)
    except GearWhineError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        code = getattr(exc, "exit_code", EXIT_USAGE)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        guard = _exit_within(SHUTDOWN_LIMIT, name, lambda: code)
        try:
            for node in reversed(nodes):
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
        finally:
            guard.cancel()  # an in-process caller (a test) must not be ended later
            # To the process's end: a signal while it leaves (DDS teardown, in atexit
            # too) is one more stop request, not an interrupt of the teardown (bounded
            # anyway); rclpy's shutdown puts Python's own handlers back, so again.
            handle_signals()
        # The interpreter's own exit (DDS teardown in atexit handlers) is bounded as well.
        atexit.register(_bound_exit, name, lambda: code)
    return code


def _exit_within(seconds: float, name: str, code: Callable[[], int]) -> threading.Timer:
    """The process ends within `seconds` unless the returned timer is cancelled first."""

    def leave() -> None:
        print(f"{name}: warning: shutting down took over {seconds:g} s; leaving anyway",
              file=sys.stderr, flush=True)
        os._exit(code())

    timer = threading.Timer(seconds, leave)
    timer.daemon = True  # it must not itself keep the process alive
    timer.start()
    return timer


def _bound_exit(name: str, code: Callable[[], int]) -> None:
    with contextlib.suppress(RuntimeError):  # newer Pythons start no thread this late
        _exit_within(SHUTDOWN_LIMIT, name, code)
