"""foxglove_node: rig messages published on ROS reach a Foxglove client, rate-limited.

The node runs as its own process on this test's ROS domain; the test publishes
serialized rig messages (the bag templates, as the plant does) and watches the
WebSocket with the minimal client of tests/foxglove_ws.py.
"""

from __future__ import annotations

import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rclpy.node import Node

from gear_whine_ros.contract.topics import GEAR_BEARING_IMU, LIVE_TOPICS, MESH
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.runtime import qos
from tests.foxglove_ws import FoxgloveClient
from tests.rig.payloads import template_payload
from tests.ros.ros_domain import ros_domain
from tests.support import ROS_DOMAINS, node_env

DOMAIN_ID = ROS_DOMAINS.new()
TIMEOUT = 30.0  # [s] bound on every wait
REPO = Path(__file__).resolve().parents[2]
MAX_RATE = 20.0  # [Hz] the node's limit in the rate test


def _env() -> dict[str, str]:
    return {**node_env(DOMAIN_ID), "PYTHONUNBUFFERED": "1"}


def _run(*params: str) -> subprocess.CompletedProcess:
    args = [a for p in params for a in ("-p", p)]
    return subprocess.run([sys.executable, "-m", "gear_whine_ros.foxglove_node", "--ros-args",
                           *args], capture_output=True, text=True, timeout=60, env=_env(),
                          check=False)


@pytest.fixture(scope="module")
def context():
    with ros_domain(DOMAIN_ID):
        yield


@pytest.fixture(scope="module")
def live_node():
    """The node process (port 0, MAX_RATE) and the port it reported; stopped by its PID."""
    proc = subprocess.Popen([sys.executable, "-m", "gear_whine_ros.foxglove_node", "--ros-args",
                             "-p", "port:=0", "-p", f"max_rate:={MAX_RATE}"], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout],
                     daemon=True).start()
    try:
        deadline, port = time.monotonic() + TIMEOUT, None
        while port is None and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                assert proc.poll() is None, f"foxglove_node exited with {proc.returncode}"
                continue
            if "live view on ws://127.0.0.1:" in line:
                port = int(line.split("ws://127.0.0.1:")[1].split()[0])
        assert port, "foxglove_node never reported its port"
        yield proc, port
    finally:
        if proc.poll() is None:  # only the process this test started, by its PID
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)


def _subscribed_client(port: int) -> tuple[FoxgloveClient, dict[int, str]]:
    client = FoxgloveClient(port, timeout=TIMEOUT)
    assert client.json()["op"] == "serverInfo"
    channels = {c["id"]: c["topic"] for c in client.json()["channels"]}
    assert set(channels.values()) == {spec.name for spec in LIVE_TOPICS}
    client.subscribe(dict(enumerate(channels)))  # subscription id i -> i-th channel
    return client, {i: channels[cid] for i, cid in enumerate(channels)}


def _until(client: FoxgloveClient, topic_of: dict[int, str], topic: str, publish) -> object:
    """Publish (again and again: discovery takes a moment) until `topic` arrives."""
    client.sock.settimeout(0.2)
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        publish()
        try:
            got, _ = client.message_data(1)
        except (TimeoutError, OSError):
            continue
        if topic_of[got[0].subscription] == topic:
            return got[0]
    raise AssertionError(f"{topic} never reached the client")


def test_published_messages_reach_the_client_unchanged(context, live_node) -> None:
    _, port = live_node
    node = Node("foxglove_test_publisher")
    imu = node.create_publisher(messages.message_class(GEAR_BEARING_IMU.msgtype),
                                GEAR_BEARING_IMU.name, qos(GEAR_BEARING_IMU))
    mesh = node.create_publisher(messages.message_class(MESH.msgtype), MESH.name, qos(MESH))
    client, topic_of = _subscribed_client(port)
    try:
        stamp = 12_345_678_901  # 12.345678901 s
        imu_bytes = template_payload(GEAR_BEARING_IMU, stamp, -3.5)
        got = _until(client, topic_of, GEAR_BEARING_IMU.name, lambda: imu.publish(imu_bytes))
        assert got.payload == imu_bytes and got.log_time == stamp
        # /rig/mesh has no header: the newest stamp forwarded before it (the imu's).
        mesh_bytes = template_payload(MESH, 0, 0.125)
        got = _until(client, topic_of, MESH.name, lambda: mesh.publish(mesh_bytes))
        assert got.payload == mesh_bytes and got.log_time == stamp
    finally:
        client.close()
        node.destroy_node()


def test_each_topic_is_forwarded_at_max_rate_at_most(context, live_node) -> None:
    _, port = live_node
    node = Node("foxglove_rate_publisher")
    imu = node.create_publisher(messages.message_class(GEAR_BEARING_IMU.msgtype),
                                GEAR_BEARING_IMU.name, qos(GEAR_BEARING_IMU))
    client, topic_of = _subscribed_client(port)
    try:
        base = 100_000_000_000
        sent = {base: template_payload(GEAR_BEARING_IMU, base, 0.0)}  # every message, by its stamp
        _until(client, topic_of, GEAR_BEARING_IMU.name, lambda: imu.publish(sent[base]))
        burst, start = 1.0, time.monotonic()  # [s] of publishing at about 1 kHz
        while (elapsed := time.monotonic() - start) < burst:
            stamp = base + 1 + int(elapsed * 1e9)
            sent[stamp] = template_payload(GEAR_BEARING_IMU, stamp, elapsed)
            imu.publish(sent[stamp])
            time.sleep(0.001)
        received = []
        client.sock.settimeout(0.5)
        while True:  # what the burst brought, until the topic is quiet
            try:
                got, _ = client.message_data(1)
            except (TimeoutError, OSError):
                break
            received.append(got[0])
    finally:
        client.close()
        node.destroy_node()
    imu_msgs = [m for m in received if topic_of[m.subscription] == GEAR_BEARING_IMU.name]
    assert len(sent) > 300  # the burst really was far above the limit (about 1 kHz)
    # At most one take per 1/MAX_RATE s over the burst (+ its delivery, + one).
    assert 3 <= len(imu_msgs) <= MAX_RATE * (burst + 0.5) + 1, len(imu_msgs)
    for m in imu_msgs:  # each one a published message, unchanged, at its own stamp
        assert sent[m.log_time] == m.payload


def test_bad_port_is_one_line_and_exit_2() -> None:
    result = _run("port:=70000")
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("foxglove_node: error:"), result.stderr
    assert "port" in lines[0]


def test_port_in_use_is_one_line_and_exit_2() -> None:
    with socket.socket() as other:
        other.bind(("127.0.0.1", 0))
        other.listen()
        port = other.getsockname()[1]
        result = _run(f"port:={port}")
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("foxglove_node: error:"), result.stderr
    assert f"127.0.0.1:{port}" in lines[0] and "in use" in lines[0].lower()


def test_node_stops_on_sigint(live_node) -> None:
    proc, _ = live_node
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)  # our own child, by its PID
    assert proc.wait(timeout=10.0) == 0
    assert time.monotonic() - sent < 5.0
