"""gear-whine replay into a subscriber in another process: every message once, in
order, on time; a standard rosbag2 MCAP bag (written by mcap_ros2, LZ4 chunks) too.

Each replay runs on its own ROS domain; the test stops only the processes it started.
"""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as McapRos2Writer

from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.replay_plan import ReplayOptions, plan
from tests.support import ROS_DOMAINS, node_env

REPO = Path(__file__).resolve().parents[2]
LISTENER = Path(__file__).with_name("bag_listener.py")
DOMAIN_REPLAY, DOMAIN_STANDARD, DOMAIN_LOOP = (ROS_DOMAINS.new() for _ in range(3))
TIMEOUT = 90.0  # [s] bound of every process of these tests
TOPICS = {"/rig/encoder": "sensor_msgs/msg/JointState",
          "/rig/gear_bearing/imu": "sensor_msgs/msg/Imu"}


def _same(received: list[str], recorded: list[bytes]) -> bool:
    """The same messages, allowing the up to 3 zero bytes DDS pads a payload with.

    Fast DDS sends a serialized message padded to a multiple of 4 bytes between
    processes (std_msgs/String "hello 10": 17 bytes recorded, 20 arrive).
    """
    if len(received) != len(recorded):
        return False
    for hex_data, data in zip(received, recorded, strict=True):
        got = bytes.fromhex(hex_data)
        if not (got.startswith(data) and len(got) - len(data) < 4 and not any(got[len(data):])):
            return False
    return True


def _env(domain: int) -> dict[str, str]:
    return node_env(domain)


def _replay_into_listener(bag: Path, out: Path, domain: int, topics: dict[str, str],
                          *replay_args: str) -> tuple[list, subprocess.CompletedProcess]:
    """Start the listener, then `gear-whine replay`; both bounded, both ours to stop."""
    listener = subprocess.Popen(
        [sys.executable, str(LISTENER), str(out), "1.5",
         *(f"{t}:{m}" for t, m in topics.items())],
        env=_env(domain), stdout=subprocess.PIPE, text=True)
    try:
        assert listener.stdout is not None and listener.stdout.readline().strip() == "ready"
        replay = subprocess.run(
            [sys.executable, "-m", "gear_whine_ros", "replay", str(bag),
             "--wait-for-subscribers", "20", *replay_args],
            check=False, env=_env(domain), capture_output=True, text=True, timeout=TIMEOUT)
        listener.wait(timeout=TIMEOUT)
    finally:
        if listener.poll() is None:
            listener.kill()  # by its PID: the one this test started
            listener.wait()
    return json.loads(out.read_text()), replay


@pytest.fixture(scope="module")
def rig_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "rig"
    simulate(RigParameters(), 0.2, out=path, progress=False)
    return path


def test_plan_follows_ros2_bag_play_options(rig_bag: Path) -> None:
    bag = read_bag(rig_bag)
    p = plan(bag, ReplayOptions(rate=2.0, topics=("/rig/encoder",), start_offset=0.05,
                                playback_duration=0.1, remap=("/rig/encoder:=/bag/encoder",)))
    times = bag.time_ns[p.indices]
    assert set(np.array(bag.topic_names)[bag.topic_of[p.indices]]) == {"/rig/encoder"}
    assert times[0] == pytest.approx(bag.time_ns[0] + 0.05e9, abs=1e5)  # the next tick
    assert times[-1] - times[0] == pytest.approx(0.1e9, abs=1e5)
    assert p.duration == pytest.approx(0.05, abs=1e-4)  # 0.1 s of bag at rate 2
    assert p.topics == {"/rig/encoder": "/bag/encoder"}
    assert p.clock_ns(0.01) == p.first_time_ns + 20_000_000  # 10 ms wall = 20 ms of bag


def test_the_runs_settings_are_replayed_only_when_named(rig_bag: Path) -> None:
    """The replaying graph's nodes publish their own latched settings (replay_plan)."""
    bag = read_bag(rig_bag)
    assert "/rig/config" in bag.topics
    assert "/rig/config" not in plan(bag, ReplayOptions()).topics
    assert "/rig/config" in plan(bag, ReplayOptions(topics=("/rig/config",))).topics


@pytest.mark.parametrize("bad", [dict(rate=0.0), dict(rate=float("nan")),
                                 dict(start_offset=-1.0), dict(clock_rate=1e6),
                                 dict(remap=("no-rule",))])
def test_bad_replay_options_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError, match="replay"):
        ReplayOptions(**bad)


def test_replay_delivers_every_message_once_in_order_on_time(rig_bag: Path,
                                                             tmp_path: Path) -> None:
    rate = 0.2
    got, replay = _replay_into_listener(rig_bag, tmp_path / "got.json", DOMAIN_REPLAY, TOPICS,
                                        "--rate", str(rate), "--topics", *TOPICS)
    assert replay.returncode == 0, replay.stderr
    bag = read_bag(rig_bag)
    for topic in TOPICS:
        expected = [bag.data[i] for i in bag.indices(topic)]
        received = [data for name, data, _ in got if name == topic]
        assert _same(received, expected)  # every message, once, in order, byte for byte
    # The pacing, over the second half of the encoder's messages: the first ones can
    # arrive bunched while the listener's side of the DDS match completes (reliable
    # delivery then hands over what was queued), which says nothing about the rate.
    arrival = np.array([t for name, _, t in got if name == "/rig/encoder"])
    stamps = bag.time_ns[bag.indices("/rig/encoder")] / 1e9
    half = len(arrival) // 2
    wall = arrival[-1] - arrival[half]
    expected = (stamps[-1] - stamps[half]) / rate
    print(f"replay: {len(got)} messages, the encoder's second half in {wall:.3f} s of wall "
          f"time for {expected:.3f} s")
    assert wall == pytest.approx(expected, rel=0.05)


def test_replay_of_a_standard_rosbag2_mcap_file_with_remap_and_clock(tmp_path: Path) -> None:
    path = tmp_path / "standard.mcap"
    with path.open("wb") as f:
        writer = McapRos2Writer(f, compression=CompressionType.LZ4)
        text = writer.register_msgdef("std_msgs/msg/String", "string data")
        imu_def = TYPESTORE.generate_msgdef("sensor_msgs/msg/Imu", ros_version=2)[0]
        imu = writer.register_msgdef("sensor_msgs/msg/Imu", imu_def)
        for k in range(50):
            t = 1_700_000_000_000_000_000 + k * 10_000_000  # 100 Hz, wall-clock epoch times
            writer.write_message("/chatter", text, {"data": f"hello {k}"}, log_time=t)
            writer.write_message("/imu", imu, {"header": {"stamp": {"sec": t // 10**9,
                                 "nanosec": t % 10**9}, "frame_id": "imu"},
                                 "linear_acceleration": {"x": float(k)}}, log_time=t)
        writer.finish()
    bag = read_bag(path)
    assert {t.msgtype for t in bag.topics.values()} == {"std_msgs/msg/String",
                                                        "sensor_msgs/msg/Imu"}
    got, replay = _replay_into_listener(
        path, tmp_path / "got.json", DOMAIN_STANDARD,
        {"/talk": "std_msgs/msg/String", "/imu": "sensor_msgs/msg/Imu",
         "/clock": "rosgraph_msgs/msg/Clock"},
        "--remap", "/chatter:=/talk", "--clock", "200")
    assert replay.returncode == 0, replay.stderr
    for bag_topic, topic in (("/chatter", "/talk"), ("/imu", "/imu")):
        expected = [bag.data[i] for i in bag.indices(bag_topic)]
        assert _same([d for name, d, _ in got if name == topic], expected)
    clocks = [bytes.fromhex(d) for name, d, _ in got if name == "/clock"]
    assert len(clocks) == pytest.approx(200 * 0.49, rel=0.25)  # 0.49 s of bag at 200 Hz
    seconds, nanoseconds = np.array([struct.unpack_from("<iI", c, 4) for c in clocks]).T
    clock_ns = seconds.astype(np.int64) * 1_000_000_000 + nanoseconds
    assert np.all(np.diff(clock_ns) >= 0)  # bag time, never backwards
    assert clock_ns[0] == pytest.approx(bag.time_ns[0], abs=20e6)
    assert clock_ns[-1] == pytest.approx(bag.time_ns[-1], abs=20e6)


def test_replay_loops_until_sigint_and_stops_promptly(rig_bag: Path) -> None:
    # Rate 50: far behind schedule (Python cannot publish 900 k messages/s), so the
    # stop request must be seen between messages, not only while waiting.
    proc = subprocess.Popen(
        [sys.executable, "-m", "gear_whine_ros", "replay", str(rig_bag), "--rate", "50",
         "--loop", "--wait-for-subscribers", "0"],
        env=_env(DOMAIN_LOOP), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(4.0)
        assert proc.poll() is None  # still looping
        proc.send_signal(signal.SIGINT)  # the process this test started, by its PID
        stopped_at = time.monotonic()
        out, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert time.monotonic() - stopped_at < 3.0
    passes = int(out.split(" pass(es)")[0].rsplit("(", 1)[1])
    assert passes >= 1, out


def test_a_replay_with_nothing_to_play_is_a_one_line_error(rig_bag: Path) -> None:
    run = subprocess.run([sys.executable, "-m", "gear_whine_ros", "replay", str(rig_bag),
                          "--start-offset", "100"], env=_env(DOMAIN_LOOP), capture_output=True,
                         text=True, timeout=TIMEOUT, check=False)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        "gear-whine replay: error: nothing to replay: the bag holds no message of the chosen "
        "topics in the chosen time range"]

