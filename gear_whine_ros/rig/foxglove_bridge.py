"""Live view of the rig in Foxglove: a WebSocket server on 127.0.0.1 (foxglove-sdk), ROS-free.

One Foxglove channel per rig topic (topics.LIVE_TOPICS), each advertised with the ROS 2
message definition (``ros2msg`` schema, from the rosbags typestore that also writes
the bags' schemas) and message encoding ``cdr``: the serialized messages the nodes
exchange are forwarded byte for byte, never decoded here. The log time of a message
is its header.stamp (simulation time); /rig/mesh and /fxlms/weights have no header
and get the newest stamp forwarded so far. The server also publishes that newest
stamp as its time (Foxglove's ``time`` capability): Foxglove takes a live message's
receive time from the server's time when there is one, else from the wall clock,
so every topic of the view shares the rig's simulation time axis.

The server binds to 127.0.0.1 only: the view is for this machine (an SSH tunnel
reaches it from another), nothing is exposed on the network.
"""

from __future__ import annotations

import dataclasses
import socket
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import foxglove
from foxglove.websocket import Capability

from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.contract.topics import LIVE_TOPICS, TopicSpec
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.options import check, spec

HOST = "127.0.0.1"  # loopback only, by design (module doc)
DEFAULT_PORT = 8765  # Foxglove's default for a WebSocket connection
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
# A stamped rig message starts with its std_msgs/Header: after the 4-byte CDR
# encapsulation header come header.stamp.sec (int32) and .nanosec (uint32). Read here
# rather than with ros/wire.stamp_of, which lives in a module that imports rclpy.
_STAMP_OFFSET = 4
_STAMP_LE = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


@dataclass(frozen=True)
class FoxgloveOptions:
    """Parameters of the live view (foxglove_node), checked like the rig's."""

    port: int = spec(DEFAULT_PORT, "-", "TCP port of the WebSocket server on 127.0.0.1 "
                      "(0: any free port, printed at start)", "chosen", low=0, high=65535)
    max_rate: float = spec(200.0, "Hz", "most messages forwarded per topic and second of "
                            "wall time; the rest are dropped (a plot needs no 10 kHz, and "
                            "the browser could not keep up with 10 topics at 10 kHz)",
                            "chosen", low=0.0, low_open=True, high=10000.0)

    def __post_init__(self) -> None:
        if not isinstance(self.port, int) or isinstance(self.port, bool):
            raise ParameterError(f"parameter 'port' = {self.port!r} must be an integer")
        if not isinstance(self.max_rate, (int, float)) or isinstance(self.max_rate, bool):
            raise ParameterError(f"parameter 'max_rate' = {self.max_rate!r} must be a number")
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))


def header_stamp(data: bytes) -> int | None:
    """header.stamp [ns] of a serialized stamped message; None if it cannot be one."""
    if len(data) < _STAMP_OFFSET + _STAMP_LE.size:
        return None
    # The encapsulation's low bit says little endian (CDR_LE, PL_CDR_LE, XCDR2 LE ...).
    layout = _STAMP_LE if data[1] & 1 else _STAMP_BE
    sec, nanosec = layout.unpack_from(data, _STAMP_OFFSET)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None  # not a valid stamp (a log time is an unsigned count of ns)
    return sec * 1_000_000_000 + nanosec


def schema(msgtype: str) -> foxglove.Schema:
    """The ros2msg schema of a message type: its definition and its dependencies'."""
    text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
    return foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING, data=text.encode())


def check_port_free(port: int) -> None:
    """Refuse a port something on 127.0.0.1 already listens on (before starting a graph).

    The server binds with SO_REUSEADDR (tokio's default on Unix), so this does too:
    a port held only by connections closing (TIME_WAIT) is usable and passes.
    """
    FoxgloveOptions(port=port)  # range check
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((HOST, port))
        except OSError as exc:
            raise ParameterError(_port_message(port, exc.strerror or str(exc))) from None


def _port_message(port: int, reason: str) -> str:
    return (f"live view: cannot listen on {HOST}:{port}: {reason} (another live view "
            "running? choose another port, or 0 for any free one)")


class FoxgloveBridge:
    """A Foxglove WebSocket server on 127.0.0.1 with one CDR channel per rig topic."""

    def __init__(self, port: int = DEFAULT_PORT, topics: Sequence[TopicSpec] = LIVE_TOPICS,
                 name: str = "gear_whine_ros rig") -> None:
        FoxgloveOptions(port=port)  # a bad port is a ParameterError naming the range
        # An own context: two bridges in one process (tests) keep their channels apart.
        self.context = foxglove.Context()
        # Channels before the server, so a client sees every topic in its first advertise.
        self.channels = {spec.name: foxglove.Channel(spec.name, schema=schema(spec.msgtype),
                                                     message_encoding=MESSAGE_ENCODING,
                                                     context=self.context)
                         for spec in topics}
        self.stamped = {spec.name: spec.frame_id is not None for spec in topics}
        self.latest = -1  # newest stamp forwarded [ns]; -1 before the first
        self.forwarded = dict.fromkeys(self.channels, 0)
        try:
            self.server = foxglove.start_server(name=name, host=HOST, port=port,
                                                capabilities=[Capability.Time],
                                                context=self.context)
        except RuntimeError as exc:  # the SDK's bind error (e.g. "Address already in use")
            for channel in self.channels.values():
                channel.close()
            reason = str(exc).removeprefix("FoxgloveError: ").removeprefix("Failed to bind port: ")
            raise ParameterError(_port_message(port, reason)) from None

    @property
    def port(self) -> int:
        """The port the server listens on (the chosen one when started with port 0)."""
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.port}"

    def forward(self, topic: str, data: bytes, log_time: int | None = None) -> bool:
        """Send one serialized message to the subscribed clients, unchanged.

        log_time [ns]: for a topic without a header (default: the newest stamp so far);
        a stamped topic always uses its header.stamp. Returns False for a message that
        cannot be one of its topic (too short for a header, an invalid stamp): dropped.
        """
        channel = self.channels.get(topic)
        if channel is None:
            raise ValueError(f"live view: {topic!r} is not one of the bridged topics")
        if self.stamped[topic]:
            stamp = header_stamp(data)
        elif log_time is not None:
            stamp = int(log_time) if log_time >= 0 else None
        else:
            stamp = max(self.latest, 0)
        if stamp is None:
            return False
        if stamp > self.latest:  # the server's time never runs backwards within a run
            self.latest = stamp
            self.server.broadcast_time(stamp)
        channel.log(bytes(data), log_time=stamp)
        self.forwarded[topic] += 1
        return True

    def close(self) -> None:
        """Stop the server and close the channels (clients see them unadvertised)."""
        self.server.stop()
        for channel in self.channels.values():
            channel.close()

    def __enter__(self) -> FoxgloveBridge:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
