"""The node graph as real processes (gear-whine rig): lock-step, real time, failures.

Each graph runs on its own ROS domain; the launcher stops only the processes it
started, by PID, and bounds every wait (rig_launcher).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.contract.run_config import CONFIG_TOPICS
from gear_whine_ros.contract.topics import (
    DIAGNOSTICS,
    DRIVE_TORQUE,
    FXLMS_WEIGHTS,
    RIG_TIMING,
    STEADY_TORQUE,
    TICK_TOPICS,
    TORQUE_RIPPLE,
)
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.cpu_load import cpu_load
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.graph.rig_launcher import run_rig
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.health import ERROR, OK
from gear_whine_ros.rig.realtime import held, verdict
from gear_whine_ros.rig.transport import Transport, weights_due
from gear_whine_ros.ros.diagnostics import DIAGNOSTICS_PERIOD
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.rig_report import findings
from tests.ros.ros_domain import ros_domain
from tests.support import ROS_DOMAINS, node_env, wait_until

REPO = Path(__file__).resolve().parents[2]
DOMAIN_LOCKSTEP, DOMAIN_REALTIME, DOMAIN_KILL, DOMAIN_REPEAT = (ROS_DOMAINS.new() for _ in range(4))
DOMAIN_NOISY, DOMAIN_NOISY_SAMPLES, DOMAIN_PROFILES = (ROS_DOMAINS.new() for _ in range(3))
DOMAIN_SILENT_PID, DOMAIN_STALL = ROS_DOMAINS.new(), ROS_DOMAINS.new()
DOMAIN_LOADED, DOMAIN_D = ROS_DOMAINS.new(), ROS_DOMAINS.new()
DURATION = 1.0  # [s] simulated: 0.5 s baseline, 0.5 s controller B
TICKS = 10_000


@pytest.fixture(scope="module", params=["blocks", "samples"])
def transport(request: pytest.FixtureRequest) -> Transport:
    return Transport(request.param)


@pytest.fixture(scope="module")
def lockstep_b(tmp_path_factory: pytest.TempPathFactory, transport: Transport):
    out = tmp_path_factory.mktemp("rig") / "b"
    # Samples transport in lock-step is composed by default (plan.composed_by_default).
    return run_rig("B", DURATION, out, domain_id=DOMAIN_LOCKSTEP, echo=False,
                   transport=transport.transport)


@pytest.fixture(scope="module")
def offline_b(tmp_path_factory: pytest.TempPathFactory, transport: Transport) -> Path:
    bag = tmp_path_factory.mktemp("offline") / "b"
    signal_b = CONTROLLERS["B"]
    control = Control(FxlmsConfig(error_signal=signal_b),
                      load_secondary_path(secondary_path_file(signal_b, transport.blocks)),
                      start_time=0.5)
    simulate(RigParameters(), DURATION, out=bag, progress=False, control=control,
             transport=transport)
    return bag


def test_lockstep_run_ends_cleanly_with_every_message(lockstep_b, transport) -> None:
    assert lockstep_b.exit_codes == {"recorder_node": 0, "pid_node": 0, "fxlms_node": 0,
                                     "plant_node": 0}, (lockstep_b.out / "logs")
    assert (lockstep_b.out / "logs" / "plant_node.pid").is_file()
    assert (lockstep_b.out / "logs" / "rig_container.log").is_file() == \
        (transport.transport == "samples")
    assert lockstep_b.summary["ticks"] == TICKS
    data = read_rig_bag(lockstep_b.bag)
    for spec in TICK_TOPICS:
        assert len(data[spec.name]["time_ns"]) == TICKS, spec.name
    n = transport.control_block  # weights after each block holding a tenth tick
    assert len(data[FXLMS_WEIGHTS.name]["time_ns"]) == sum(
        weights_due(k - n + 1, k) for k in range(n, TICKS + 1, n))
    stamps = data["/rig/encoder"]["stamp_ns"]
    np.testing.assert_array_equal(np.diff(stamps), 100_000)  # no gap, no duplicate
    print(f"\nlockstep B, {DURATION:g} s: {lockstep_b.summary['wall_s']:.2f} s wall "
          f"({lockstep_b.summary['real_time_factor']:.3f}x real time)")


def test_lockstep_b_attenuates_y_g_at_the_mesh_orders(lockstep_b) -> None:
    f = findings(lockstep_b)
    assert not f.missing
    db = f.attenuation_db["y_g_ddot"]
    print(f"\ny_g'' change at orders 1-3 (0.75-1.00 s vs 0.20-0.50 s): {np.round(db, 1)} dB")
    assert np.all(db < -15.0), db


def _largest_difference(graph_bag: Path, offline_bag: Path) -> float:
    """Every message of the offline bag in the graph's: stamps and integers equal, the
    largest float difference relative to its field's range returned."""
    graph, offline = read_rig_bag(graph_bag), read_rig_bag(offline_bag)
    assert set(offline) <= set(graph)
    # The graph's own topics: its health (every run) and its timing (realtime only).
    assert set(graph) - set(offline) == {DIAGNOSTICS.name, RIG_TIMING.name}
    assert not len(graph[RIG_TIMING.name]["time_ns"])
    worst = 0.0
    for topic, fields in offline.items():
        for name, values in fields.items():
            if isinstance(values, np.ndarray) and values.size:
                other = graph[topic][name]
                assert other.shape == values.shape, (topic, name)
                if values.dtype.kind == "f":
                    scale = max(float(np.max(np.abs(values))), 1e-300)
                    worst = max(worst, float(np.max(np.abs(other - values))) / scale)
                else:
                    np.testing.assert_array_equal(other, values, err_msg=f"{topic} {name}")
    for spec in CONFIG_TOPICS:  # the nodes' latched settings, as the offline runner's
        assert graph[spec.name]["texts"] == offline[spec.name]["texts"], spec.name
    return worst


def test_controller_d_in_the_lockstep_graph_equals_the_offline_runner(tmp_path: Path) -> None:
    """D's estimate is made in fxlms_node from the sensor block, as offline in the block
    loop: the same samples, and the mesh force at the orders comes down."""
    run = run_rig("D", DURATION, tmp_path / "d", domain_id=DOMAIN_D, echo=False)
    signal_d = CONTROLLERS["D"]
    control = Control(FxlmsConfig(error_signal=signal_d),
                      load_secondary_path(secondary_path_file(signal_d, True)),
                      start_time=0.5)
    simulate(RigParameters(), DURATION, out=tmp_path / "offline", progress=False,
             control=control)
    assert _largest_difference(run.bag, tmp_path / "offline") <= 1e-9
    d = analysis.load(run.bag)
    before, after = (analysis.analyse(d, *w) for w in ((0.2, 0.5), (0.8, 1.0)))
    fn = 20 * np.log10(before.normal_force_orders / after.normal_force_orders)
    assert np.all(fn >= 20.0), fn


def test_lockstep_graph_equals_the_offline_runner(lockstep_b, offline_b) -> None:
    worst = _largest_difference(lockstep_b.bag, offline_b)
    a = analysis.analyse(analysis.load(lockstep_b.bag), 0.75, 1.0)
    b = analysis.analyse(analysis.load(offline_b), 0.75, 1.0)
    db = {k: 20 * np.log10(a.orders[k] / b.orders[k]) for k in a.orders}
    print(f"\ngraph vs offline: largest sample difference {worst:g} of the field's range; "
          f"order amplitudes within {max(float(np.max(np.abs(v))) for v in db.values()):.2e} dB")
    # The same compiled updates with the same timing: identical samples when every process
    # loads the numba cache; a process that compiled cold has differed by an ulp.
    assert worst <= 1e-9
    for label, values in db.items():
        assert np.all(np.abs(values) <= 0.5), (label, values)


@pytest.mark.parametrize(("transport", "domain"), [("blocks", DOMAIN_NOISY),
                                                   ("samples", DOMAIN_NOISY_SAMPLES)])
def test_lockstep_graph_equals_the_offline_runner_with_noisy_sensors_and_an_inverter(
        tmp_path: Path, transport: str, domain: int) -> None:
    """The rig's sensors on (encoder counts, accelerometer noise from a seed) and an
    inverter (current loop, delay, limit, resolution): the graph's samples and its
    /drive/torque are still the offline runner's, noise included."""
    sensors = {"encoder_counts": 2**16, "accelerometer_noise_density": 5e-4,
               "noise_seed": 5}
    inverter = {"current_loop_bandwidth": 1500.0, "inverter_delay": 150e-6,
                "torque_limit": 100.0, "torque_resolution": 0.01}
    params = tmp_path / "sensors.yaml"
    params.write_text(yaml.safe_dump({
        "/**/plant_node": {"ros__parameters": {**sensors, **inverter}},
        "/**/fxlms_node": {"ros__parameters": {"control_start": 0.1}}}))
    run = run_rig("B", 0.3, tmp_path / "noisy", params=params, domain_id=domain,
                  echo=False, transport=transport)
    assert run.exit_codes["plant_node"] == 0, run.out / "logs"
    signal_b = CONTROLLERS["B"]
    blocks = transport == "blocks"
    control = Control(FxlmsConfig(error_signal=signal_b),
                      load_secondary_path(secondary_path_file(signal_b, blocks)),
                      start_time=0.1)
    offline = tmp_path / "offline"
    simulate(RigParameters(), 0.3, out=offline, progress=False, control=control,
             transport=Transport(transport), sensors=SensorParameters(**sensors),
             inverter=InverterParameters(**inverter))
    worst = _largest_difference(run.bag, offline)
    print(f"\nnoisy sensors and an inverter ({transport}), graph vs offline: largest "
          f"sample difference {worst:g}")
    assert worst <= 1e-9
    bag = read_rig_bag(run.bag)
    applied, steady, ripple = (bag[t.name]["wrench.torque.z"]
                               for t in (DRIVE_TORQUE, STEADY_TORQUE, TORQUE_RIPPLE))
    # /drive/torque is what the inverter applied (delayed, lagging), not the command.
    assert np.max(np.abs(applied - (steady + ripple))) > 0.01


def test_lockstep_graph_equals_the_offline_runner_along_speed_and_load_profiles(
        tmp_path: Path) -> None:
    """A short run-up and a load step given as gear-whine rig's options: every node
    follows them at the same instants as the offline runner (the plant's load, the
    PID's set point and feed-forward), sample for sample."""
    profiles = {"speed_profile": "ramp:200:230:0.2:0.05", "load_profile": "steps:0.15=25"}
    run = run_rig("B", 0.3, tmp_path / "profiles", domain_id=DOMAIN_PROFILES, echo=False,
                  profiles=profiles)
    assert run.exit_codes["plant_node"] == 0, run.out / "logs"
    signal_b = CONTROLLERS["B"]
    control = Control(FxlmsConfig(error_signal=signal_b),
                      load_secondary_path(secondary_path_file(signal_b, True)),
                      start_time=0.5)
    offline = tmp_path / "offline"
    simulate(RigParameters(**profiles), 0.3, out=offline, progress=False, control=control,
             transport=Transport())
    worst = _largest_difference(run.bag, offline)
    print(f"\nprofiles, graph vs offline: largest sample difference {worst:g}")
    assert worst <= 1e-9
    speed = analysis.load(run.bag).gear_speed
    assert float(np.mean(speed[-100:])) * 70 / (2 * np.pi) > 225.0  # it did run up


def test_lockstep_is_deterministic(lockstep_b, transport: Transport, tmp_path: Path) -> None:
    """A second run, 0.2 s past the FxLMS's start at 0.5 s, equals the first sample for
    sample: the controller's adaptation included."""
    again = run_rig("B", 0.7, tmp_path / "again", domain_id=DOMAIN_REPEAT, echo=False,
                    transport=transport.transport)
    first, second = read_rig_bag(lockstep_b.bag), read_rig_bag(again.bag)
    n = again.summary["ticks"]
    assert n == 7000
    ripple = second[TORQUE_RIPPLE.name]["wrench.torque.z"]
    assert np.all(ripple[:4990] == 0.0) and np.max(np.abs(ripple[5100:])) > 1e-3
    worst = 0.0
    for topic in (spec.name for spec in TICK_TOPICS):
        for name, values in second[topic].items():
            if isinstance(values, np.ndarray) and values.size:
                if values.dtype.kind != "f":  # stamps and log times: exactly equal
                    np.testing.assert_array_equal(values, first[topic][name][:n],
                                                  err_msg=f"{topic} {name}")
                    continue
                scale = max(float(np.max(np.abs(values))), 1e-300)
                worst = max(worst, float(np.max(np.abs(values - first[topic][name][:n])))
                            / scale)
    print(f"\nrepeated lock-step run: largest sample difference {worst:g} of the range")
    assert worst <= 1e-9  # identical with a warm numba cache (see the equivalence test)


@pytest.mark.parametrize("load", [0, 2])
def test_realtime_smoke_has_timing_within_target(tmp_path: Path, load: int) -> None:
    # Samples transport at 500 Hz: a tick per control period (the kill test below runs
    # blocks at 10 kHz). With a load of two CPU-bound processes at normal priority (as
    # many as the machine has CPUs): the real-time path keeps its priority over them.
    with cpu_load(load):
        run = run_rig("none", 3.0, tmp_path / "rt", mode="realtime", rate=500.0,
                      domain_id=DOMAIN_LOADED if load else DOMAIN_REALTIME, echo=False,
                      transport="samples")
    assert run.exit_codes["plant_node"] == 0
    timing = run.summary["timing"]
    print(f"\nrealtime 500 Hz, 3 s, load {load}: {timing['deadline_misses']:.0f} late of "
          f"{timing['blocks']:.0f} blocks, jitter p99 {timing['jitter_p99_us']:.0f} us, "
          f"command age p99 {timing['command_age_p99']:.1f} blocks, latency p50/p99 "
          f"{timing['latency_p50_us']:.0f}/{timing['latency_p99_us']:.0f} us")
    assert run.summary["ticks"] == 1500 and timing["blocks"] == 1500
    for key in ("deadline_misses", "jitter_p99_us", "command_age_p99",
                "latency_p99_us", "stale_blocks"):
        assert np.isfinite(timing[key]), key
    # The run's last word: held or not at its rate, with the figures it was judged on.
    plant_lines = (run.out / "logs" / "plant_node.log").read_text().splitlines()
    assert [x for x in plant_lines if x.startswith("plant_node: real time ")][-1] == \
        f"plant_node: {verdict(timing, 500.0)}"
    # A smoke test, not the performance target (bench/graph.py measures that): loose
    # bounds that a working real-time loop meets on a loaded 2-core machine too.
    assert timing["miss_fraction"] < 0.05
    assert timing["command_age_p99"] <= 5.0
    assert not findings(run).missing  # realtime records every tick as well
    # The plant and the controller on the real-time path (core/realtime_setup.py): as
    # root, everything granted; otherwise each refusal named in the summary and the log.
    pid_log = (run.out / "logs" / "pid_node.log").read_text()
    if os.geteuid() == 0:
        assert run.summary["realtime_refused"] == []
        cpus = sorted(os.sched_getaffinity(0))
        theirs = cpus[:-1] if len(cpus) > 1 else cpus  # the plant keeps the highest
        assert (f"real time: SCHED_FIFO 40 on CPU {', '.join(map(str, theirs))}, memory "
                "locked") in pid_log
        plant_log = (run.out / "logs" / "plant_node.log").read_text()
        assert f"real time: SCHED_FIFO 50 on CPU {cpus[-1]}, memory locked" in plant_log
    else:
        assert run.summary["realtime_refused"] and "no real-time priority" in pid_log


def _kill_fxlms_once_ticking(out: Path, after: float, killed: list[int],
                             node: str = "fxlms_node") -> None:
    """Watch the plant's log; once it ticks, SIGKILL the node we started (by PID)."""
    log = out / "logs" / "plant_node.log"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if log.is_file() and "ticking" in log.read_text():
            break
        time.sleep(0.05)
    time.sleep(after)
    pid = int((out / "logs" / f"{node}.pid").read_text())
    os.kill(pid, signal.SIGKILL)
    killed.append(pid)


def test_a_stalled_recorder_holds_the_lockstep_plant_within_its_window(
        tmp_path: Path) -> None:
    """Back-pressure: while the recorder is stopped (SIGSTOP, by its PID), the plant's
    simulated time (on /clock) advances by at most recorder_window ticks plus a record
    batch, then stands; once the recorder goes on, the run ends with every tick."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    out = tmp_path / "stall"
    # The plant's wait for the recorder ends at command_timeout; after the stall a lost
    # sample's repair takes up to a heartbeat period (3 s): the default 5 s would not
    # leave room for both here.
    patient = tmp_path / "patient.yaml"
    patient.write_text("plant_node:\n  ros__parameters:\n    command_timeout: 20.0\n")
    runs: list = []
    thread = threading.Thread(target=lambda: runs.append(run_rig(
        "none", 20.0, out, params=patient, domain_id=DOMAIN_STALL, echo=False)), daemon=True)
    with ros_domain(DOMAIN_STALL):
        node = rclpy.create_node("stall_watcher")
        latest: list[int] = []
        node.create_subscription(Clock, "/clock", lambda m: latest.append(
            m.clock.sec * 1_000_000_000 + m.clock.nanosec), 100)
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)

        def spin_for(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)

        try:
            thread.start()
            log = out / "logs" / "plant_node.log"
            wait_until(lambda: log.is_file() and "ticking" in log.read_text(), 120,
                       "the plant never started ticking", step=lambda: spin_for(0.05))
            # This watcher's match with the plant's /clock can take seconds (discovery
            # between two processes; a 5 s run ended before it once): it must hear the
            # clock before the stall, or it has nothing to compare.
            wait_until(lambda: bool(latest), 20, "no /clock heard from the plant",
                       step=lambda: spin_for(0.01))
            spin_for(0.3)
            recorder = int((out / "logs" / "recorder_node.pid").read_text())
            os.kill(recorder, signal.SIGSTOP)
            try:
                spin_for(0.5)  # what was on its way arrives
                held = latest[-1]
                spin_for(2.0)
                stood = latest[-1]
            finally:
                os.kill(recorder, signal.SIGCONT)
            thread.join(timeout=120)
        finally:
            executor.remove_node(node)
            node.destroy_node()
    assert runs, "the run did not end"
    run = runs[0]
    window = run.setup.plant.recorder_window * 100_000  # [ns] of ticks at 10 kHz
    print(f"\nrecorder stopped: the plant stood at {held / 1e9:.4f} s, "
          f"{(stood - held) / 1e6:.1f} ms later {stood / 1e9:.4f} s (window {window / 1e6:g} ms)")
    assert 0 < held < 20e9
    assert stood == held  # it waits, it does not run on
    assert run.exit_codes["plant_node"] == 0
    assert run.summary["ticks"] == 200_000
    assert not findings(run).missing


def test_a_pid_that_falls_silent_in_lockstep_stops_the_plant_naming_it(
        tmp_path: Path) -> None:
    """The speed loop is not optional: a killed pid_node ends the lock-step run after
    command_timeout with one line naming it, and the bag keeps every tick up to there."""
    out = tmp_path / "silent"
    short = tmp_path / "short.yaml"
    short.write_text("plant_node:\n  ros__parameters:\n    command_timeout: 1.0\n")
    killed: list[int] = []
    watcher = threading.Thread(target=_kill_fxlms_once_ticking,
                               args=(out, 0.5, killed, "pid_node"), daemon=True)
    watcher.start()
    run = run_rig("none", 30.0, out, params=short, domain_id=DOMAIN_SILENT_PID, echo=False)
    watcher.join(timeout=5)
    assert killed, "the watcher never killed pid_node"
    assert run.exit_codes["pid_node"] == -signal.SIGKILL
    assert run.exit_codes["plant_node"] == 1
    log = (out / "logs" / "plant_node.log").read_text()
    line = next(x for x in log.splitlines() if x.startswith("plant_node: error: "))
    assert "lockstep: no answer to the tick at" in line and "within 1 s" in line, line
    assert "pid_node" in line or "nobody publishes /drive/steady_torque" in line, line
    assert "Traceback" not in log
    ticks = run.summary["ticks"]
    assert 0 < ticks < 300_000  # stopped long before the 30 s
    assert not findings(run).missing  # every tick it made is in the bag


def test_killing_the_fxlms_in_realtime_fades_the_ripple_and_keeps_the_deadlines(
        tmp_path: Path) -> None:
    out = tmp_path / "kill"
    early = tmp_path / "early.yaml"  # the controller on at once, so it is running when killed
    early.write_text("fxlms_node:\n  ros__parameters:\n    control_start: 0.02\n")
    killed: list[int] = []
    watcher = threading.Thread(target=_kill_fxlms_once_ticking, args=(out, 1.5, killed),
                               daemon=True)
    watcher.start()
    run = run_rig("B", 3.0, out, mode="realtime", params=early, domain_id=DOMAIN_KILL,
                  echo=False)
    watcher.join(timeout=5)
    assert killed, "the watcher never killed fxlms_node"
    assert run.exit_codes["plant_node"] == 0
    assert run.exit_codes["fxlms_node"] == -signal.SIGKILL
    log = (out / "logs" / "plant_node.log").read_text()
    assert "ripple: no command for 50 ms, its ripple fades to zero" in log
    data = read_rig_bag(run.bag)  # a valid, finalised bag, every tick on every topic
    ticks = run.summary["ticks"]
    assert ticks == 30_000
    assert not findings(run).missing
    ripple = data[TORQUE_RIPPLE.name]["wrench.torque.z"]
    weights = data[FXLMS_WEIGHTS.name]["time_ns"]
    # The FxLMS's last coefficients (its weights come with them) are held for the stale
    # limit, then the ripple fades out over ripple_fade and stays exactly zero.
    plant = run.setup.plant
    period = run.setup.rig.sensor_period
    held_from = round(weights[-1] * 1e-9 / period)
    stale = round(plant.command_max_age / period)
    fade = round(plant.ripple_fade / period)
    last = int(np.flatnonzero(ripple)[-1])  # index of the last non-zero ripple (tick + 1)
    block = run.setup.transport.block_size
    assert held_from + stale - 2 * block <= last + 1 <= held_from + stale + fade + 3 * block
    np.testing.assert_array_equal(ripple[last + 1:], 0.0)
    # Faded, not cut: over the fade's second half (a mesh period, 5 ms, or more) the
    # ripple is at most half of what the held coefficients gave before the fade.
    before = np.max(np.abs(ripple[last - fade - 200 : last - fade]))
    assert 0.0 < np.max(np.abs(ripple[last - fade // 2 : last + 1])) < 0.6 * before
    assert ticks - last > 5000  # and the plant went on without the FxLMS
    # /diagnostics in the bag: the plant says ERROR about the silent FxLMS after the kill
    # (and not before), within the stale limit and a diagnostics period (its stamp: the
    # plant's simulated time, which runs at about real time here). The names: the nodes'
    # fully qualified ones (the root namespace here).
    statuses = _diagnostics(run.bag)
    assert {"/plant_node: timing", "/plant_node: commands", "/fxlms_node: controller",
            "/recorder_node: recording"} <= {name for _, name, _, _ in statuses}
    commands = [(t, level, message) for t, name, level, message in statuses
                if name == "/plant_node: commands"]
    killed_at = weights[-1] * 1e-9
    errors = [(t, message) for t, level, message in commands if level == ERROR]
    assert errors, commands
    early_news = [(t, level, message) for t, level, message in commands
                  if t < killed_at and level != OK]
    assert not early_news, (killed_at, early_news)
    assert killed_at < errors[0][0] <= killed_at + plant.command_max_age + DIAGNOSTICS_PERIOD
    assert "/drive/ripple_coefficients" in errors[0][1]
    timing = run.summary["timing"]
    print(f"\nFxLMS killed at {held_from * period:.3f} s; the ripple zero from "
          f"{(last + 2) * period:.3f} s; {timing['deadline_misses']:.0f} late blocks of "
          f"{timing['blocks']:.0f}; /diagnostics in the bag: '/plant_node: commands' ERROR "
          f"at {errors[0][0]:.3f} s ({errors[0][1]})")
    assert timing["miss_fraction"] < 0.01  # a smoke bound: bench/graph.py measures it
    # Every block from the stale limit after the kill to the end applied a stale ripple.
    stale_from = held_from + stale
    assert ticks - stale_from - 2 * block <= timing["stale_blocks"] * block \
        <= ticks - stale_from + 2 * block
    assert not held(timing)


def _diagnostics(bag: Path) -> list[tuple[float, str, int, str]]:
    """(header stamp [s], status name, level, message) of every status on /diagnostics."""
    out = []
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == DIAGNOSTICS.name]
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
            out += [(stamp, s.name, int(s.level), s.message) for s in message.status]
    return out


def _node(module: str, *args: str, domain: int) -> subprocess.CompletedProcess:
    env = node_env(domain)
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True,
                          text=True, timeout=60, env=env, check=False)


@pytest.mark.parametrize("text, needle", [
    ("plant_node:\n  ros__parameters:\n    mode: [unclosed\n", "not valid YAML at line"),
    ("- just\n- a list\n", "need node sections"),
])
def test_malformed_parameter_file_is_one_line_and_exit_2(tmp_path: Path, text: str,
                                                         needle: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    result = _node("gear_whine_ros.plant_node", "--ros-args", "--params-file", str(bad),
                   domain=DOMAIN_KILL)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "[ERROR]" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("plant_node: error: parameter file")
    assert needle in lines[0], lines[0]


def test_bad_plant_option_is_one_line_and_exit_2() -> None:
    result = _node("gear_whine_ros.plant_node", "--ros-args", "-p", "mode:=sometimes",
                   domain=DOMAIN_KILL)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().startswith("plant_node: error:")
    assert "'mode'" in result.stderr


def test_rig_refuses_a_bad_parameter_file_before_starting_anything(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("fxlms_node:\n  ros__parameters:\n    step_size: -1.0\n")
    result = subprocess.run(
        [sys.executable, "-m", "gear_whine_ros", "rig", "--controller", "B", "--duration",
         "0.1", "--out", str(tmp_path / "run"), "--params", str(bad)],
        capture_output=True, text=True, timeout=60, check=False,
        env={**os.environ, "PYTHONPATH": str(REPO)})
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert "step_size" in result.stderr and result.stderr.startswith("gear-whine: error:")
    assert not (tmp_path / "run").exists()
