"""fxlms_node: pairs encoder and error by stamp, answers like the ROS-free FxLMS."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.errors import InputFileError, ParameterError
from gear_whine_ros.fxlms_node import FxlmsNode
from gear_whine_ros.resources import secondary_path_file
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.runtime import qos
from gear_whine_ros.topics import (
    ENCODER,
    FXLMS_WEIGHTS,
    GEAR_BEARING_IMU,
    JOINT_NAMES,
    TORQUE_RIPPLE,
)
from tests.ros.ros_domain import ros_domain

DOMAIN_ID = 175
TIMEOUT = 10.0
SPEED = 2 * math.pi * 200 / 70
TICKS = 60


@pytest.fixture(scope="module")
def context():
    with ros_domain(DOMAIN_ID):
        yield


def _inputs(k: int) -> tuple[int, float, float]:
    stamp = 100_000 * (k + 1)
    theta = SPEED * stamp * 1e-9
    return stamp, theta, math.cos(70 * theta) if k != 40 else math.nan


def test_answers_each_paired_tick_like_the_core(context) -> None:
    node = FxlmsNode(parameter_overrides=[Parameter("control_start", value=0.0)])
    probe = Node("probe")
    ripples: list[WrenchStamped] = []
    weights: list[Float64MultiArray] = []
    enc = probe.create_publisher(JointState, ENCODER.name, qos(ENCODER))
    imu = probe.create_publisher(Imu, GEAR_BEARING_IMU.name, qos(GEAR_BEARING_IMU))
    probe.create_subscription(WrenchStamped, TORQUE_RIPPLE.name, ripples.append,
                              qos(TORQUE_RIPPLE))
    probe.create_subscription(Float64MultiArray, FXLMS_WEIGHTS.name, weights.append,
                              qos(FXLMS_WEIGHTS))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    try:
        deadline = time.monotonic() + TIMEOUT
        while (enc.get_subscription_count() == 0 or imu.get_subscription_count() == 0
               or node.sink.publisher.get_subscription_count() == 0):
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, "no discovery"
        for k in range(TICKS):
            stamp, theta, error = _inputs(k)
            joints = JointState(name=list(JOINT_NAMES), position=[0.0, theta, 0.0, 0.0],
                                velocity=[SPEED, SPEED, 0.0, 0.0])
            joints.header.stamp = messages.stamp(stamp)
            acc = Imu()
            acc.header.stamp = messages.stamp(stamp)
            acc.linear_acceleration.y = error
            if k % 2:  # the error may come before or after the encoder
                imu.publish(acc)
                enc.publish(joints)
            else:
                enc.publish(joints)
                imu.publish(acc)
        while len(ripples) < TICKS or len(weights) < TICKS // 10:
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, f"only {len(ripples)} answers"
    finally:
        ex.shutdown()
        probe.destroy_node()
        node.destroy_node()
    signal = "gear_bearing_loa"
    reference = FxlmsController(FxlmsConfig(error_signal=signal),
                                load_secondary_path(secondary_path_file(signal)), 1e-4, 70, 200.0)
    reference.enabled = True
    expected = [reference.update(theta, SPEED, error)
                for theta, error in (_inputs(k)[1:] for k in range(TICKS))]
    assert [messages.stamp_ns(r.header.stamp) for r in ripples] == [
        _inputs(k)[0] for k in range(TICKS)]
    np.testing.assert_allclose([r.wrench.torque.z for r in ripples], expected, rtol=1e-12)
    assert np.isfinite([r.wrench.torque.z for r in ripples]).all()
    assert node.bad_messages == 1  # the NaN error sample, reported once
    np.testing.assert_allclose(weights[-1].data, reference.weights, rtol=1e-12)


def test_table_for_another_signal_is_refused(context, tmp_path) -> None:
    with pytest.raises(InputFileError, match="is for error signal"):
        FxlmsNode(parameter_overrides=[
            Parameter("error_signal", value="pinion_angular_acceleration"),
            Parameter("secondary_path", value=str(secondary_path_file("gear_bearing_loa")))])


def test_wrong_parameter_type_is_a_parameter_error(context) -> None:
    with pytest.raises(ParameterError, match="'control_start'"):
        FxlmsNode(parameter_overrides=[Parameter("control_start", value="soon")])
