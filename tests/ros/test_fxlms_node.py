"""fxlms_node: answers each sensor block like the ROS-free FxLMS, in both transports."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.contract.topics import (
    FXLMS_COEFFICIENTS,
    FXLMS_WEIGHTS,
    RIPPLE_COEFFICIENTS,
    SENSOR_BLOCK,
    TORQUE_RIPPLE,
)
from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.fxlms_node import FxlmsNode
from gear_whine_ros.rig.transport import COEFFICIENT_COLUMNS, ORDER_ROWS, harmonic_from_rows
from gear_whine_ros.ros import messages
from gear_whine_ros.ros.block_wire import BlockWire
from gear_whine_ros.ros.runtime import qos
from tests.ros.ros_domain import ros_domain
from tests.ros.sensor_blocks import sensor_block
from tests.support import ROS_DOMAINS

DOMAIN_ID = ROS_DOMAINS.new()
TIMEOUT = 10.0
SPEED = 2 * math.pi * 200 / 70
TICKS = 60
COEFFICIENTS = BlockWire(ORDER_ROWS, COEFFICIENT_COLUMNS)


@pytest.fixture(scope="module")
def context():
    with ros_domain(DOMAIN_ID):
        yield


def _inputs(k: int) -> tuple[int, float, float]:
    """Tick k + 1: stamp [ns], gear angle, error (NaN once: a broken sensor sample)."""
    stamp = 100_000 * (k + 1)
    theta = SPEED * stamp * 1e-9
    return stamp, theta, math.cos(70 * theta) if k != 40 else math.nan


def _reference(blocks: bool) -> FxlmsController:
    signal = "gear_bearing_loa"
    return FxlmsController(FxlmsConfig(error_signal=signal),
                           load_secondary_path(secondary_path_file(signal, blocks)), 1e-4, 70,
                           200.0)


@pytest.mark.parametrize("transport, size", [("samples", 1), ("blocks", 10)])
def test_answers_each_block_like_the_core(context, transport: str, size: int) -> None:
    blocks = transport == "blocks"
    node = FxlmsNode(parameter_overrides=[Parameter("control_start", value=0.0),
                                          Parameter("transport", value=transport),
        Parameter("block_size", value=size)])
    probe = Node("probe")
    got: dict[str, list] = {"answer": [], "report": [], "weights": []}
    pub = probe.create_publisher(Float64MultiArray, SENSOR_BLOCK.name, qos(SENSOR_BLOCK))
    answer = (RIPPLE_COEFFICIENTS, Float64MultiArray) if blocks else (TORQUE_RIPPLE,
                                                                      WrenchStamped)
    probe.create_subscription(answer[1], answer[0].name, got["answer"].append, qos(answer[0]),
                              raw=blocks)
    probe.create_subscription(Float64MultiArray, FXLMS_COEFFICIENTS.name, got["report"].append,
                              qos(FXLMS_COEFFICIENTS), raw=True)
    probe.create_subscription(Float64MultiArray, FXLMS_WEIGHTS.name, got["weights"].append,
                              qos(FXLMS_WEIGHTS))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    ticks = [_inputs(k) for k in range(TICKS)]
    try:
        deadline = time.monotonic() + TIMEOUT
        while (pub.get_subscription_count() == 0
               or node.sink.publisher.get_subscription_count() == 0
               or node.weights_pub.get_subscription_count() == 0):
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, "no discovery"
        for b in range(TICKS // size):
            part = ticks[b * size : (b + 1) * size]
            pub.publish(sensor_block(b * size + 1, position_gear=[t[1] for t in part],
                                     velocity_gear=np.full(size, SPEED),
                                     gear_bearing_accel_y=[t[2] for t in part]))
        while len(got["answer"]) < TICKS // size or len(got["weights"]) < TICKS // 10:
            ex.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, f"only {len(got['answer'])} answers"
    finally:
        ex.shutdown()
        probe.destroy_node()
        node.destroy_node()
    reference = _reference(blocks)
    assert node.bad_messages == 1  # the NaN error sample, reported once
    if blocks:
        for b, data in enumerate(got["answer"]):
            part = ticks[b * size : (b + 1) * size]
            reference.update_block(np.array([t[1] for t in part]), np.full(size, SPEED),
                                   np.array([t[2] for t in part]), b * size + 1, 0)
            command = harmonic_from_rows(COEFFICIENTS.decode(data))
            assert round(command.time * 1e9) == part[-1][0]  # from the block's end on
            # The mesh-period mean of the weights (FxlmsController.mesh_period_mean).
            np.testing.assert_allclose(command.weights, reference.mesh_period_mean(),
                                       rtol=1e-12)
            assert command.gain == 1.0 and command.teeth == 70 and command.joint == 1
        assert not got["report"]  # the weights travel in the coefficients
    else:
        reference.enabled = True
        expected = [reference.update(theta, SPEED, error) for _, theta, error in ticks]
        assert [messages.stamp_ns(r.header.stamp) for r in got["answer"]] == [
            t[0] for t in ticks]
        np.testing.assert_allclose([r.wrench.torque.z for r in got["answer"]], expected,
                                   rtol=1e-12)
        assert np.isfinite([r.wrench.torque.z for r in got["answer"]]).all()
        reports = [harmonic_from_rows(COEFFICIENTS.decode(d)) for d in got["report"]]
        assert [round(r.time * 1e9) for r in reports] == [t[0] for t in ticks[9::10]]
    np.testing.assert_allclose(got["weights"][-1].data, reference.weights, rtol=1e-12)


def test_table_for_another_signal_is_refused(context, tmp_path) -> None:
    with pytest.raises(InputFileError, match="is for error signal"):
        FxlmsNode(parameter_overrides=[
            Parameter("error_signal", value="pinion_angular_acceleration"),
            Parameter("secondary_path", value=str(secondary_path_file("gear_bearing_loa")))])


def test_wrong_parameter_type_is_a_parameter_error(context) -> None:
    with pytest.raises(ParameterError, match="'control_start'"):
        FxlmsNode(parameter_overrides=[Parameter("control_start", value="soon")])
