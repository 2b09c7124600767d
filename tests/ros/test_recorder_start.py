"""recorder_node announces /recorder/progress (the plant starts once it sees it) only
when it holds the plant's latched settings (/rig/config) and can record the weights:
with `fxlms` once it has matched their publisher, so a short run never ends before the
recorder and the plant and the FxLMS discovered each other.

The recorder runs as a process of its own on the test's own ROS domain; the test stops
only that process, by its PID.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from std_msgs.msg import Float64MultiArray, String

from gear_whine_ros.contract import run_config
from gear_whine_ros.contract.run_config import RIG_CONFIG
from gear_whine_ros.contract.topics import FXLMS_COEFFICIENTS, RECORD_BLOCK, RECORDER_PROGRESS
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.ros.runtime import qos
from tests.ros.processes import stop
from tests.ros.ros_domain import ros_domain
from tests.support import ROS_DOMAINS, node_env

REPO = Path(__file__).resolve().parents[2]
DOMAINS = {False: ROS_DOMAINS.new(), True: ROS_DOMAINS.new()}  # by the recorder's `fxlms`
TIMEOUT = 60.0  # [s] bound of every wait here (a cold start compiles first)
WITHOUT = 2.0  # [s] a recorder that waits for weights stays silent this long at least


def _start(out: Path, domain: int, fxlms: bool) -> subprocess.Popen:
    env = node_env(domain)
    return subprocess.Popen(
        [sys.executable, "-m", "gear_whine_ros.recorder_node", "--ros-args",
         "-p", f"output:={out}", "-p", f"fxlms:={str(fxlms).lower()}"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait(until) -> bool:
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        if until():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.parametrize("fxlms", [False, True])
def test_progress_is_announced_once_the_weights_can_be_recorded(tmp_path: Path,
                                                                fxlms: bool) -> None:
    with ros_domain(DOMAINS[fxlms]):
        import rclpy

        node = rclpy.create_node("recorder_start_probe")
        recorder = _start(tmp_path / "bag", DOMAINS[fxlms], fxlms)
        try:
            assert _wait(lambda: node.count_subscribers(RECORD_BLOCK.name) > 0), \
                "the recorder never subscribed"

            def silent() -> None:
                silent_until = time.monotonic() + WITHOUT
                while time.monotonic() < silent_until:
                    assert node.count_publishers(RECORDER_PROGRESS.name) == 0
                    time.sleep(0.05)

            silent()  # no plant's settings yet
            # The plant's settings, latched, published before the recorder could match.
            config = node.create_publisher(String, RIG_CONFIG.name, qos(RIG_CONFIG))
            config.publish(String(data=run_config.encode(
                RIG_CONFIG.name, run_config.rig_settings(RigParameters()))))
            if fxlms:
                silent()
                # The FxLMS's report of its weights appears.
                node.create_publisher(Float64MultiArray, FXLMS_COEFFICIENTS.name,
                                      qos(FXLMS_COEFFICIENTS))
            assert _wait(lambda: node.count_publishers(RECORDER_PROGRESS.name) > 0)
        finally:
            code, _, err = stop(recorder, signal.SIGINT, TIMEOUT)
            node.destroy_node()
        assert code == 0, err
