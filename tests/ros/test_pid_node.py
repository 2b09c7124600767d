"""pid_node: one stamped answer per sensor block, equal to the ROS-free PID's."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.contract.topics import SENSOR_BLOCK, STEADY_TORQUE
from gear_whine_ros.control.pid import PidGains, PidSpeedController
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.pid_node import PidNode
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.runtime import qos
from tests.ros.ros_domain import ros_domain
from tests.ros.sensor_blocks import sensor_block
from tests.support import ROS_DOMAINS, node_env

DOMAIN_ID = ROS_DOMAINS.new()
TIMEOUT = 10.0  # [s] bound on every wait


@pytest.fixture(scope="module")
def context():
    with ros_domain(DOMAIN_ID):
        yield


@pytest.mark.parametrize("transport, size", [("samples", 1), ("blocks", 10)])
def test_answers_each_block_like_the_core_pid(context, transport: str, size: int) -> None:
    node = PidNode(parameter_overrides=[Parameter("start", value="rest"),
                                        Parameter("transport", value=transport),
        Parameter("block_size", value=size)])
    probe = Node("probe")
    answers: list[WrenchStamped] = []
    pub = probe.create_publisher(Float64MultiArray, SENSOR_BLOCK.name, qos(SENSOR_BLOCK))
    probe.create_subscription(WrenchStamped, STEADY_TORQUE.name, answers.append,
                              qos(STEADY_TORQUE))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    speeds = np.linspace(0.0, 18.0, 20 * size).reshape(20, size)
    try:
        deadline = time.monotonic() + TIMEOUT
        while pub.get_subscription_count() == 0 or node.publisher.get_subscription_count() == 0:
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, "the nodes did not discover each other"
        for b, block in enumerate(speeds):
            pub.publish(sensor_block(b * size + 1, velocity_drive=block))
        pub.publish(sensor_block(20 * size + 1, velocity_drive=np.full(size, math.nan)))
        pub.publish(sensor_block(21 * size + 1, velocity_drive=np.zeros(size + 1)))  # wrong size
        while len(answers) < 21:
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, f"only {len(answers)} answers"
        end = time.monotonic() + 0.3
        while time.monotonic() < end:  # the block of the wrong size is not answered
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        probe.destroy_node()
        node.destroy_node()
    reference = PidSpeedController(PidGains(), 2 * math.pi * 200 / 70, 1e-4 * size)
    expected = [reference.update(float(np.mean(b))) for b in speeds]
    expected.append(reference.update(math.nan))
    assert len(answers) == 21
    # Stamped with each block's last sample: the tick it answers.
    assert [messages.stamp_ns(a.header.stamp) for a in answers] == [
        100_000 * size * (k + 1) for k in range(21)]
    np.testing.assert_allclose([a.wrench.torque.z for a in answers], expected, rtol=1e-12)
    assert answers[-1].wrench.torque.z == answers[-2].wrench.torque.z  # NaN: held
    assert node.bad_messages == 2


def test_bad_parameter_is_a_parameter_error(context) -> None:
    with pytest.raises(ParameterError, match="'kp'"):
        PidNode(parameter_overrides=[Parameter("kp", value=-1.0)])


@pytest.mark.graph
def test_bad_parameter_on_the_command_line_is_one_line_and_exit_2() -> None:
    env = node_env(DOMAIN_ID)
    result = subprocess.run(
        [sys.executable, "-m", "gear_whine_ros.pid_node", "--ros-args", "-p", "kp:=-1.0"],
        capture_output=True, text=True, timeout=60, env=env, check=False)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines == [lines[0]] and lines[0].startswith("pid_node: error:") and "'kp'" in lines[0]


@pytest.mark.graph
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_node_process_stops_on_a_signal_within_a_second(sig: int) -> None:
    env = node_env(DOMAIN_ID)
    proc = subprocess.Popen([sys.executable, "-m", "gear_whine_ros.pid_node"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(3.0)  # started and spinning
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        sent = time.monotonic()
        proc.send_signal(sig)
        assert proc.wait(timeout=5.0) == 0
        assert time.monotonic() - sent < 1.0
    finally:
        if proc.poll() is None:  # only the process this test started, by its PID
            proc.kill()
            proc.wait(timeout=5.0)
