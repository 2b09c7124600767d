"""The what-if on the ROS graph: `gear-whine replay` plays a baseline bag's encoder and
error topics into fxlms_node in observer mode; its ripples equal `gear-whine whatif`'s.

Three processes (the node, a listener, the replay) on this file's own ROS domain; the
test stops only the ones it started, by PID.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag_reader import deserialize
from gear_whine_ros.contract.topics import ENCODER, GEAR_BEARING_IMU, TORQUE_RIPPLE
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies import whatif
from tests.support import ROS_DOMAINS, node_env

REPO = Path(__file__).resolve().parents[2]
LISTENER = Path(__file__).with_name("bag_listener.py")
DOMAIN_ID = ROS_DOMAINS.new()
TIMEOUT = 120.0  # [s] bound of every process here (a cold numba cache compiles first)
CONTROL_START = 0.2  # [s]
SAMPLES = Transport("samples")  # a baseline bag of the paper's timing, a ripple per tick
DURATION = 0.3  # [s] of the baseline bag
# Slow enough that a loaded 2-core machine takes every tick: a reliable KEEP_LAST writer
# drops what a lagging reader has not taken once its history is full (measured: at 0.25
# ticks went missing beside two busy processes, at 0.1 none did).
REPLAY_RATE = 0.1


def _env() -> dict[str, str]:
    return node_env(DOMAIN_ID)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)  # a process this test started, by its PID
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_replayed_bag_into_the_observer_node_answers_like_the_whatif(tmp_path: Path) -> None:
    bag = tmp_path / "baseline"
    simulate(RigParameters(), DURATION, out=bag, progress=False, transport=SAMPLES)
    node = subprocess.Popen(
        [sys.executable, "-m", "gear_whine_ros.fxlms_node", "--ros-args",
         "-p", "observer:=true", "-p", f"control_start:={CONTROL_START}",
         "-p", "transport:=samples"],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # Ready once it has matched the node's ripple publisher: nothing is lost to discovery.
    listener = subprocess.Popen(
        [sys.executable, str(LISTENER), str(tmp_path / "got.json"), "3", "--matched",
         f"{TORQUE_RIPPLE.name}:{TORQUE_RIPPLE.msgtype}"],
        env=_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert listener.stdout is not None and listener.stdout.readline().strip() == "ready"
        # The replay waits until the node subscribes to both topics (it compiles first).
        replay = subprocess.run(
            [sys.executable, "-m", "gear_whine_ros", "replay", str(bag), "--rate", str(REPLAY_RATE),
             "--topics", ENCODER.name, GEAR_BEARING_IMU.name,
             "--wait-for-subscribers", str(TIMEOUT)],
            env=_env(), capture_output=True, text=True, timeout=TIMEOUT, check=False)
        assert replay.returncode == 0, replay.stderr
        listener.wait(timeout=TIMEOUT)
    finally:
        _stop(node)
        _stop(listener)
    ripples = [deserialize(bytes.fromhex(data), TORQUE_RIPPLE.msgtype)
               for _, data, _ in json.loads((tmp_path / "got.json").read_text())]
    stamps = np.array([r.header.stamp.sec * 10**9 + r.header.stamp.nanosec for r in ripples])
    torques = np.array([r.wrench.torque.z for r in ripples])

    rec = whatif.read_recording(bag, "gear_bearing_loa")
    w = whatif.what_if(rec, FxlmsConfig(), load_secondary_path(
        secondary_path_file("gear_bearing_loa", blocks=False)), control_start=CONTROL_START,
        transport=SAMPLES)
    expected = dict(zip(np.round(rec.time * 1e9).astype(np.int64).tolist(), w.ripple,
                        strict=True))
    # Every tick was answered once, in order (the listener and the replay both waited
    # for their matches), each as the what-if computes it.
    assert stamps.tolist() == list(expected)
    np.testing.assert_allclose(torques, [expected[t] for t in stamps.tolist()],
                               rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(torques)) > 0.05  # it did adapt
    print(f"\nobserver via replay: {len(ripples)} ripples, max |y| "
          f"{np.max(np.abs(torques)):.3f} N m, equal to the what-if")
