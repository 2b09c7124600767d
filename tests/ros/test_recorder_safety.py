"""recorder_node never loses what it wrote: SIGINT or SIGTERM gives a complete bag, SIGKILL a bag
that `bag repair` restores up to the last closed chunk, a full disk a clean stop. The
test plays the plant: it publishes record blocks, M_d = k at tick k.

The recorder runs as a process of its own on the test's own ROS domain (set by the
`context` fixture in the environment); the test publishes to it and stops only that
process, by its PID.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.mcap_reader import read_mcap
from gear_whine_ros.bag.repair import repair
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.topics import (
    DRIVE_TORQUE,
    FXLMS_COEFFICIENTS,
    FXLMS_WEIGHTS,
    RECORD_BLOCK,
    TICK_TOPICS,
)
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.recorder_node import QUIET
from gear_whine_ros.rig.transport import (
    COEFFICIENT_COLUMNS,
    ORDER_ROWS,
    RECORD_COLUMNS,
    SAMPLE_ROWS,
)
from gear_whine_ros.ros.block_wire import BlockWire
from gear_whine_ros.ros.runtime import qos
from tests.ros.processes import stop
from tests.ros.ros_domain import ros_domain
from tests.support import ROS_DOMAINS, node_env

REPO = Path(__file__).resolve().parents[2]
DOMAIN_UNWRITABLE = ROS_DOMAINS.new()
TIMEOUT = 30.0
CHUNK_PERIOD = 0.2  # [s] the recorder's chunk_period here
PERIOD_NS = 100_000  # stamps of the published ticks: 10 kHz
BLOCK = 10  # ticks per record block
RECORDS = BlockWire(SAMPLE_ROWS, RECORD_COLUMNS)


@pytest.fixture
def context(ros_domain_id: int):
    # A domain per test: a SIGKILLed recorder stays on its domain's discovery for its
    # lease time, and a publisher would count it as a subscriber.
    with ros_domain(ros_domain_id):
        import rclpy

        node = rclpy.create_node("recorder_safety_publisher")
        yield node, node.create_publisher(Float64MultiArray, RECORD_BLOCK.name,
                                          qos(RECORD_BLOCK))
        node.destroy_node()


@pytest.fixture
def started():
    """The recorder processes a test starts; any still running at its end (a failed
    assertion) is killed, by its PID."""
    procs: list[subprocess.Popen] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=TIMEOUT)


def _start_recorder(out: Path, limit_bytes: int | None = None,
                    domain: int | None = None, *args: str) -> subprocess.Popen:
    """The recorder as a process; `limit_bytes`: its files may not grow beyond that."""
    # The child sets its own limit before it starts (no preexec_fn: rclpy has threads).
    start = ("import resource, runpy, sys; "
             f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit_bytes}, {limit_bytes})); "
             "sys.argv[0] = 'recorder_node'; "
             "runpy.run_module('gear_whine_ros.recorder_node', run_name='__main__')"
             if limit_bytes else
             "import runpy; runpy.run_module('gear_whine_ros.recorder_node', "
             "run_name='__main__')")
    env = node_env(domain if domain is not None
                   else int(os.environ["ROS_DOMAIN_ID"]))  # the context fixture's
    return subprocess.Popen(
        [sys.executable, "-c", start, "--ros-args",
         "-p", f"output:={out}", "-p", f"chunk_period:={CHUNK_PERIOD}", *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _block(first: int) -> bytes:
    """Record block of ticks first..first+BLOCK-1: M_d = k at tick k, the rest zero."""
    rows = np.zeros((BLOCK, len(RECORD_COLUMNS)))
    k = np.arange(first, first + BLOCK)
    rows[:, 0] = k * PERIOD_NS * 1e-9
    rows[:, RECORD_COLUMNS.index("drive_torque")] = k
    return RECORDS.encode(rows)


def _publish(context, count: int, rate: float = 2000.0, stop_if=None) -> list[float]:
    """Publish `count` ticks in record blocks, `rate` ticks per second, once the recorder
    listens; the send time of each tick (its block's)."""
    _, pub = context
    deadline = time.monotonic() + TIMEOUT
    while pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline, "the recorder never subscribed"
        time.sleep(0.01)
    sent = []
    for first in range(1, count + 1, BLOCK):
        pub.publish(_block(first))
        sent += [time.monotonic()] * BLOCK
        time.sleep(BLOCK / rate)
        if stop_if is not None and stop_if():
            break
    return sent


def _stamps(path: Path) -> list[int]:
    bag = read_bag(path)
    return bag.time_ns[bag.indices(DRIVE_TORQUE.name)].tolist()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_gives_a_complete_bag_with_every_message(context, started,
                                                              tmp_path: Path, sig: int) -> None:
    out = tmp_path / "bag"
    rec = _start_recorder(out)
    started.append(rec)
    _publish(context, 1000)
    code, _, err = stop(rec, sig, TIMEOUT)
    assert code == 0, err
    assert _stamps(out) == [k * PERIOD_NS for k in range(1, 1001)]


def test_sigkill_then_repair_recovers_every_closed_chunk(context, started,
                                                        tmp_path: Path) -> None:
    out = tmp_path / "bag"
    rec = _start_recorder(out)
    started.append(rec)
    sent = _publish(context, 3000)
    # The recorder writes every tick once its input has been quiet for QUIET, and closes
    # the chunk within a chunk period after: the whole stream is in closed chunks then.
    time.sleep(QUIET + 5 * CHUNK_PERIOD)
    stop(rec, signal.SIGKILL, TIMEOUT)
    with pytest.raises(InputFileError, match="repair"):
        read_bag(out)  # unfinished: refused with the way out, not a traceback
    salvage = read_mcap(out / "bag.mcap", strict=False)
    result = repair(out)
    stamps = _stamps(out)
    print(f"killed: {len(salvage.data)} messages in {len(salvage.chunks)} closed chunks, "
          f"{len(stamps)} after repair, of {len(sent)} sent")
    assert result.repaired == ["bag.mcap", "metadata.yaml"]
    # Every tick message of every closed chunk, on each per-tick topic (beside them the
    # nodes' /diagnostics).
    ticks = {spec.name for spec in TICK_TOPICS}
    tick_messages = sum(salvage.channels[cid].topic in ticks for cid in salvage.channel_ids)
    assert len(stamps) * len(TICK_TOPICS) == tick_messages
    assert stamps == [k * PERIOD_NS for k in range(1, len(sent) + 1)]  # every tick sent
    assert (out / "bag.mcap.orig").exists()  # the original is kept


def test_a_full_disk_stops_the_recorder_cleanly_keeping_what_it_wrote(context, started,
                                                                      tmp_path: Path) -> None:
    out = tmp_path / "bag"
    # The file may not grow beyond 3 MB: a chunk or two (a tick's nine messages are
    # about 1 kB), then the disk is full.
    rec = _start_recorder(out, limit_bytes=3_000_000)
    started.append(rec)
    _publish(context, 20000, rate=5000.0, stop_if=lambda: rec.poll() is not None)
    _, err = rec.communicate(timeout=TIMEOUT)  # it stops by itself, once the disk is full
    assert rec.returncode == 2, err
    # The limit also keeps Fast DDS from its shared-memory segment (it says so and uses
    # UDP): only the recorder's own lines are the recorder's report.
    lines = [line for line in err.splitlines() if line.startswith("recorder_node")]
    assert len(lines) == 1 and "cannot write bag" in lines[0] and "repair" in lines[0], err
    assert "Traceback" not in err
    repair(out)
    stamps = _stamps(out)
    assert stamps and stamps == [k * PERIOD_NS for k in range(1, len(stamps) + 1)]


def test_an_unwritable_output_is_refused_at_start(started, tmp_path: Path) -> None:
    for out in (tmp_path / "no" / "such" / "dir", Path("/proc/gear_whine_bag")):
        rec = _start_recorder(out, domain=DOMAIN_UNWRITABLE)
        started.append(rec)
        _, err = rec.communicate(timeout=TIMEOUT)
        assert rec.returncode == 2
        assert len(err.strip().splitlines()) == 1 and "bag" in err, err


def _coefficients(tick: int, orders: tuple[int, ...], weight: float) -> bytes:
    """The FxLMS's report after tick `tick`: w_cos = w_sin = `weight` at each order."""
    rows = np.zeros((len(orders), len(COEFFICIENT_COLUMNS)))
    rows[:, :5] = (tick * PERIOD_NS * 1e-9, 1, 62, 20.0, 1.0)  # time, gear, z_g, limit, gain
    rows[:, 5] = orders
    rows[:, 6:8] = weight
    return BlockWire(ORDER_ROWS, COEFFICIENT_COLUMNS).encode(rows)


def test_weights_of_other_orders_or_malformed_are_not_recorded(context, started,
                                                               tmp_path: Path) -> None:
    node, blocks = context
    report = node.create_publisher(Float64MultiArray, FXLMS_COEFFICIENTS.name,
                                   qos(FXLMS_COEFFICIENTS))
    out = tmp_path / "bag"
    rec = _start_recorder(out, None, None, "-p", "transport:=samples")  # weights per 10 ticks
    started.append(rec)
    deadline = time.monotonic() + TIMEOUT
    while blocks.get_subscription_count() == 0 or report.get_subscription_count() == 0:
        assert time.monotonic() < deadline, "the recorder never subscribed"
        time.sleep(0.01)
    for first in range(1, 301, BLOCK):
        last = first + BLOCK - 1
        if first != 151:  # a record block lost on the way: counted, not hidden
            blocks.publish(_block(first))
        if last == 100:
            report.publish(_coefficients(last, (1, 2), 1.0))  # other orders: other columns
        elif last == 200:
            report.publish(_coefficients(last, (1, 2, 3), math.nan))  # not finite
        else:
            report.publish(_coefficients(last, (1, 2, 3), last))
        time.sleep(0.005)
    code, said, err = stop(rec, signal.SIGINT, TIMEOUT)
    assert code == 0 and "Traceback" not in err, err
    assert f"{FXLMS_COEFFICIENTS.name}: a malformed message not recorded" in err
    assert "lost: 10 ticks" in said, said
    weights = read_rig_bag(out)[FXLMS_WEIGHTS.name]
    kept = [t for t in range(10, 301, 10) if t not in (100, 160, 200)]  # 160: no tick
    assert weights["time_ns"].tolist() == [t * PERIOD_NS for t in kept]
    assert weights["fields"] == ("w_cos_1", "w_sin_1", "w_cos_2", "w_sin_2", "w_cos_3",
                                 "w_sin_3")
    np.testing.assert_array_equal(weights["data"], np.repeat(kept, 6).reshape(-1, 6))
