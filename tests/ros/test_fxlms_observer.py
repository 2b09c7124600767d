"""fxlms_node in observer mode, as a process, fed a recorded bag's messages.

The test process publishes the baseline bag's encoder and error messages itself (a
replay whose plant does not react); the node must answer exactly what `gear-whine
whatif` computes open loop over the same ticks.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.contract.topics import (
    ENCODER,
    FXLMS_WEIGHTS,
    GEAR_BEARING_IMU,
    JOINT_NAMES,
    TORQUE_RIPPLE,
)
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.fxlms_node import FxlmsNode
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics.motor import HarmonicRipple
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.runtime import qos
from gear_whine_ros.studies import whatif
from tests.ros.ros_domain import ros_domain
from tests.support import ROS_DOMAINS, node_env

DOMAIN_ID = ROS_DOMAINS.new()
REPO = Path(__file__).resolve().parents[2]
SIGNAL = "gear_bearing_loa"
FIRST, TICKS = 2000, 600  # the ticks replayed: 0.2-0.26 s of the bag
STARTUP = 60.0  # [s] bound on the node's start (a cold numba cache compiles)
TIMEOUT = 20.0  # [s] bound on the answers
CONTROL_START = 0.1  # [s] the node's: the handshake ticks come before, the replay after
SAMPLES = Transport("samples")  # a ripple per tick, compared tick by tick


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> whatif.Recording:
    bag = tmp_path_factory.mktemp("observer") / "baseline"
    simulate(RigParameters(), 0.3, out=bag, progress=False, transport=SAMPLES)
    rec = whatif.read_recording(bag, SIGNAL)
    ticks = slice(FIRST, FIRST + TICKS)
    return dataclasses.replace(rec, **{name: getattr(rec, name)[ticks] for name in
                                       ("time", "theta_gear", "gear_speed", "error", "ripple")})


def _start_node() -> subprocess.Popen:
    env = node_env(DOMAIN_ID)
    return subprocess.Popen(
        [sys.executable, "-m", "gear_whine_ros.fxlms_node", "--ros-args",
         "-p", "observer:=true", "-p", f"control_start:={CONTROL_START}",
         "-p", "transport:=samples"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen) -> None:
    """Stop the node this test started, by its PID: SIGINT, then kill."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)


def test_observer_node_answers_like_the_whatif(recording: whatif.Recording) -> None:
    proc = _start_node()
    ripples: list[WrenchStamped] = []
    weights: list[Float64MultiArray] = []
    try:
        with ros_domain(DOMAIN_ID):
            probe = Node("observer_probe")
            enc = probe.create_publisher(JointState, ENCODER.name, qos(ENCODER))
            imu = probe.create_publisher(Imu, GEAR_BEARING_IMU.name, qos(GEAR_BEARING_IMU))
            got = probe.create_subscription(WrenchStamped, TORQUE_RIPPLE.name, ripples.append,
                                            qos(TORQUE_RIPPLE))
            probe.create_subscription(Float64MultiArray, FXLMS_WEIGHTS.name, weights.append,
                                      qos(FXLMS_WEIGHTS))
            ex = SingleThreadedExecutor()
            ex.add_node(probe)
            try:
                deadline = time.monotonic() + STARTUP
                while (enc.get_subscription_count() == 0 or imu.get_subscription_count() == 0
                       or got.get_publisher_count() == 0):
                    ex.spin_once(timeout_sec=0.05)
                    assert proc.poll() is None, proc.communicate()[1]
                    assert time.monotonic() < deadline, "fxlms_node never appeared"

                def publish(stamp: int, theta: float, speed: float, error: float) -> None:
                    joints = JointState(name=list(JOINT_NAMES), position=[0.0, theta, 0.0, 0.0],
                                        velocity=[0.0, speed, 0.0, 0.0])
                    joints.header.stamp = messages.stamp(stamp)
                    acc = Imu()
                    acc.header.stamp = messages.stamp(stamp)
                    acc.linear_acceleration.y = error
                    enc.publish(joints)
                    imu.publish(acc)

                # Handshake: ticks before control_start until one is answered (both sides
                # matched); the controller answers them zero and keeps its state.
                k = 0
                while not ripples:
                    k += 1
                    publish(k * 100_000, 0.0, recording.gear_speed[0], 0.0)
                    for _ in range(4):
                        ex.spin_once(timeout_sec=0.05)
                    assert time.monotonic() < deadline, "fxlms_node never answered"
                for _ in range(4):  # answers to the handshake still in flight
                    ex.spin_once(timeout_sec=0.05)
                ripples.clear()
                weights.clear()
                for k in range(TICKS):
                    publish(round(recording.time[k] * 1e9), recording.theta_gear[k],
                            recording.gear_speed[k], recording.error[k])
                    ex.spin_once(timeout_sec=0.0)
                deadline = time.monotonic() + TIMEOUT
                while len(ripples) < TICKS or len(weights) < TICKS // 10:
                    ex.spin_once(timeout_sec=0.05)
                    assert time.monotonic() < deadline, f"only {len(ripples)} answers"
            finally:
                ex.shutdown()
                probe.destroy_node()
    finally:
        _stop(proc)
    path = load_secondary_path(secondary_path_file(SIGNAL, blocks=False))
    w = whatif.what_if(recording, FxlmsConfig(), path, control_start=float(recording.time[0]),
                       transport=SAMPLES)
    assert [messages.stamp_ns(r.header.stamp) for r in ripples] == [
        round(t * 1e9) for t in recording.time]
    np.testing.assert_allclose([r.wrench.torque.z for r in ripples], w.ripple, rtol=1e-12,
                               atol=1e-15)
    assert np.max(np.abs(w.ripple)) > 0.05  # it did adapt
    last = TICKS - 1 - next(k for k in range(TICKS)
                            if round(recording.time[TICKS - 1 - k] / recording.period) % 10 == 0)
    np.testing.assert_allclose(weights[-1].data, w.weights[last], rtol=1e-12)


def test_observer_parameter_must_be_a_bool() -> None:
    with ros_domain(DOMAIN_ID), pytest.raises(ParameterError, match="'observer'"):
        FxlmsNode(parameter_overrides=[Parameter("observer", value=3)])


class _Commands:
    """A torque sink that keeps what the node sends (the coefficients of each block)."""

    def __init__(self) -> None:
        self.sent: list[HarmonicRipple] = []

    def send(self, stamp_ns: int, torque: float) -> None:
        raise AssertionError("blocks transport sends coefficients")

    def send_harmonic(self, ripple: HarmonicRipple, angle: float, speed: float) -> None:
        self.sent.append(ripple)

    def close(self) -> None:
        pass


def test_observer_in_blocks_sends_the_whatifs_weights_at_each_block_end(tmp_path) -> None:
    """Blocks transport: a replayed bag's per-sample topics in, the coefficients of each
    block out, with the weights `gear-whine whatif` (blocks) has at the block's end."""
    bag = tmp_path / "baseline"
    simulate(RigParameters(), 0.3, out=bag, progress=False)
    rec = whatif.read_recording(bag, SIGNAL)
    blocks = Transport()
    w = whatif.what_if(rec, FxlmsConfig(), load_secondary_path(secondary_path_file(SIGNAL)),
                       control_start=0.1, transport=blocks)
    sink = _Commands()
    with ros_domain(DOMAIN_ID):
        node = FxlmsNode(sink=sink, parameter_overrides=[
            Parameter("observer", value=True), Parameter("control_start", value=0.1)])
        try:
            for k in range(len(rec.time)):
                stamp = round(rec.time[k] * 1e9)
                joints = JointState(name=list(JOINT_NAMES),
                                    position=[0.0, rec.theta_gear[k], 0.0, 0.0],
                                    velocity=[0.0, rec.gear_speed[k], 0.0, 0.0])
                joints.header.stamp = messages.stamp(stamp)
                acc = Imu()
                acc.header.stamp = messages.stamp(stamp)
                acc.linear_acceleration.y = rec.error[k]
                node.on_encoder(serialize_message(joints))
                node.on_error_signal(serialize_message(acc))
        finally:
            node.destroy_node()
    ticks = np.round(rec.time / rec.period).astype(int)
    ends = np.flatnonzero(ticks % blocks.block_size == 0)
    assert len(sink.sent) == len(ends)
    for command, end in zip(sink.sent, ends, strict=True):
        assert round(command.time * 1e9) == round(rec.time[end] * 1e9)
        np.testing.assert_allclose(command.weights, w.weights[end], rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(w.weights[-1])) > 0.05  # it did adapt
