"""Offline runner: plant + PID (+ FxLMS) in one process, no DDS, optionally recorded.

Timing of one tick k (sample instant t_k = k T, k = 1..N): the plant has integrated
[t_(k-1), t_k] under the drive torque commanded at t_(k-1) and samples its sensors
at t_k; the controllers answer with the commands for [t_k, t_(k+1)), stamped t_k.
So every topic has one message per tick, and /drive/torque at t_k is the M_d applied
from t_k on (M_d = T_s + y exactly with the ideal motor; through the inverter's
reference, delay and current loop otherwise). The ROS node graph keeps the same timing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag import RigBagWriter
from gear_whine_ros.bag.tick_assembly import TickAssembler, Ticks, record_stamps, ticks_batch
from gear_whine_ros.contract import run_config
from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.pid import PidGains, PidSpeedController, check_loop_rate
from gear_whine_ros.control.secondary_path import SecondaryPath
from gear_whine_ros.control.weight_map import WeightMap
from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.core.progress import Progress
from gear_whine_ros.offline.block_loop import BlockLoop
from gear_whine_ros.offline.closed_loop import ClosedLoop
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import MESH, Plant
from gear_whine_ros.physics.profiles import Profile, ProfileSchedule
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.transport import (
    WEIGHT_DECIMATION,
    RecordJoiner,
    Transport,
    tick_stamp,
    weights_due,
)

BATCH_TICKS = 2000  # ticks per compiled call and bag write: amortised, yet flushed often
MESH_COLUMN = {name: MESH.start + i for i, name in enumerate(MESH_FIELDS)}
SETPOINT_TOLERANCE = 0.01  # a summary whose mesh frequency is further off says so


class RunningSummary:
    """Summary figures of the steady part of a run, accumulated batch by batch.

    The steady window starts at min(0.5 s, half the run): after the PID's start-up
    (about 0.2 s from rest), and still half of a short run.
    """

    def __init__(self, window_start: float, teeth_gear: int,
                 speed: Profile | None = None) -> None:
        self.window_start = window_start
        self.teeth_gear = teeth_gear
        self.speed = speed  # the set point's profile: its mean over the window is the target
        self.count = 0
        self._sums = np.zeros(5)  # gear speed, F_N, friction loss, T_s, target mesh freq.
        self._te = [math.inf, -math.inf]
        self._fn = [math.inf, -math.inf]

    def add(self, times: np.ndarray, rows: np.ndarray, steady: np.ndarray) -> None:
        keep = times >= self.window_start
        if not np.any(keep):
            return
        r = rows[keep]
        te = r[:, MESH_COLUMN["transmission_error"]]
        fn = r[:, MESH_COLUMN["normal_force"]]
        self.count += len(r)
        target = self.speed.at(times[keep]).sum() if self.speed is not None else 0.0
        self._sums += [r[:, kn.O_VEL + 1].sum(), fn.sum(),
                       r[:, MESH_COLUMN["friction_power_loss_mean"]].sum(), steady[keep].sum(),
                       target]
        self._te = [min(self._te[0], te.min()), max(self._te[1], te.max())]
        self._fn = [min(self._fn[0], fn.min()), max(self._fn[1], fn.max())]

    def figures(self) -> dict[str, float]:
        mean = self._sums / max(self.count, 1)
        return {
            "mesh_frequency_hz": float(mean[0] * self.teeth_gear / (2 * np.pi)),
            "transmission_error_pp_m": float(self._te[1] - self._te[0]),
            "normal_force_mean_n": float(mean[1]),
            "normal_force_pp_n": float(self._fn[1] - self._fn[0]),
            "friction_loss_mean_w": float(mean[2]),
            "steady_torque_mean_nm": float(mean[3]),
            "target_mesh_frequency_hz": float(mean[4]) if self.speed is not None else math.nan,
        }


@dataclass
class SimulationResult:
    """What a run produced; rows (layout of kernel.sample_period) only if kept."""

    params: RigParameters
    duration: float  # [s] simulated
    wall_time: float  # [s]
    figures: dict[str, float]
    time: np.ndarray | None = None  # [s] sample instants
    rows: np.ndarray | None = None  # (N, kernel.N_OUT)
    steady_torque: np.ndarray | None = None  # [N m] applied from each tick on
    torque_ripple: np.ndarray | None = None  # [N m]
    drive_torque: np.ndarray | None = None  # [N m] M_d
    weights: np.ndarray | None = None  # (M, 2 harmonics) FxLMS weights as recorded
    weights_time: np.ndarray | None = None  # [s] (M,) the ticks they follow
    counts: dict[str, int] = field(default_factory=dict)
    controller: FxlmsController | None = None
    transport: Transport | None = None

    @property
    def real_time_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else float("inf")

    def mesh(self, name: str) -> np.ndarray:
        if self.rows is None:
            raise ValueError("the run did not keep its rows (keep_rows=False)")
        return self.rows[:, MESH_COLUMN[name]]

    def summary(self) -> dict[str, float]:
        target = self.figures.get("target_mesh_frequency_hz", math.nan)
        return {**self.figures, "duration_s": self.duration, "wall_time_s": self.wall_time,
                "real_time_factor": self.real_time_factor,
                "target_mesh_frequency_hz": (self.params.mesh_frequency if math.isnan(target)
                                             else target)}


def check_output_dir(out: str | Path) -> Path:
    """A bag directory must not exist yet and its parent must be a writable directory."""
    out = Path(out)
    if out.exists():
        raise InputFileError(f"--out {out}: exists already (a bag is never overwritten)")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InputFileError(f"--out {out}: parent directory {parent} does not exist")
    return out


def check_pid_can_hold(plant: Plant, gains: PidGains) -> None:
    """Refuse a load (anywhere on the load profile) the PID's output limits cannot
    balance (the rig would run away)."""
    ratio = plant.geometry.base_radius_gear / plant.geometry.base_radius_pinion
    profile = plant.params.profiles.load
    for load in profile.range:
        needed = load * ratio
        if not gains.output_min < needed < gains.output_max:
            what = (f"parameter 'load_torque' = {load:g} N m" if profile.constant
                    else f"the load profile's {load:g} N m")
            raise ParameterError(
                f"{what} needs a steady drive torque of {needed:.4g} N m, outside the PID "
                f"output limits ({gains.output_min:g}, {gains.output_max:g}) N m "
                "(output_min, output_max)"
            )


@dataclass(frozen=True)
class Control:
    """The torque-ripple controller of a run: FxLMS options, its table, when it starts."""

    config: FxlmsConfig
    secondary_path: SecondaryPath
    start_time: float = 0.5  # [s] baseline warm-up before the controller switches on
    initial_weights: tuple[float, ...] | None = None  # default: zeros
    adapt: bool = True  # False: the weights stay fixed (a sine dwell)
    weight_map: WeightMap | None = None  # learned weights per speed (control.weight_map)


def run_ticks(duration: float, period: float, transport: Transport) -> int:
    """Ticks of a run of `duration` [s]: whole blocks in block transport (the nearest
    number, at least one), so that every block is a control period."""
    ticks = max(1, round(duration / period))
    if transport.blocks:
        ticks = max(1, round(ticks / transport.block_size)) * transport.block_size
    return ticks


def simulate(
    params: RigParameters,
    duration: float,
    gains: PidGains | None = None,
    out: str | Path | None = None,
    progress: bool = True,
    keep_rows: bool = True,
    control: Control | None = None,
    injection: np.ndarray | None = None,
    transport: Transport | None = None,
    sensors: SensorParameters | None = None,
    inverter: InverterParameters | None = None,
) -> SimulationResult:
    """Run plant + PID (+ FxLMS) for `duration` seconds of simulated time.

    sensors: what the controllers and the bag see of the sampled signals
    (physics.sensors; default ideal). inverter: what the torque commands go through to
    the rig (physics.inverter; default ideal).

    transport: how the controllers see the samples and command the motor
    (transport.py; default blocks of 20, the graph's default). keep_rows=False holds
    only one batch in memory (long runs); the summary and the bag are the same either
    way. injection: an extra torque added to the ripple (secondary-path
    identification), one value per tick with samples, per physics step with blocks.
    """
    transport = transport or Transport()
    gains = gains or PidGains()
    plant = Plant(params, sensors=sensors, inverter=inverter)
    check_pid_can_hold(plant, gains)
    ticks = run_ticks(duration, plant.period, transport)
    check_loop_rate(gains, params.motor_side_inertia, plant.period * transport.control_block)
    pid = PidSpeedController(gains, plant.target_gear_speed,
                             plant.period * transport.control_block)
    schedule = params.profiles
    if (ahead := schedule.feedforward(0.0)) is not None:
        pid.set_feedforward(float(ahead))  # the load profile's (physics.profiles)
    if params.start == "feedforward":
        pid.preset(plant.static_drive_torque, plant.target_gear_speed)
    fxlms = None
    if control is not None:
        fxlms = FxlmsController(control.config, control.secondary_path, plant.period,
                                params.teeth_gear, plant.at_start.mesh_frequency,
                                schedule.speed.range, control.weight_map)
        if control.initial_weights is not None:
            fxlms.weights[:] = control.initial_weights
        fxlms.adapting = control.adapt
    enable_tick = round(control.start_time / plant.period) if control else 2**62
    per = plant.steps if transport.blocks else 1
    if injection is not None and len(injection) != ticks * per:
        unit = "physics steps" if transport.blocks else "ticks"
        raise ValueError(f"injection has {len(injection)} values, the run {ticks * per} "
                         f"{unit}")
    summary = RunningSummary(min(0.5, 0.5 * ticks * plant.period), params.teeth_gear,
                             schedule.speed)
    weight_fields = fxlms.weight_fields() if fxlms is not None else None
    writer = (RigBagWriter(check_output_dir(out), weight_fields=weight_fields)
              if out is not None else None)
    if writer is not None:
        _write_settings(writer, params, control, transport)
    bar = Progress(ticks * plant.period, "simulate") if progress else None
    batches = (_block_batches(plant, pid, fxlms, enable_tick, transport.block_size, ticks,
                              injection, schedule) if transport.blocks
               else _sample_batches(plant, pid, fxlms, enable_tick, ticks, injection,
                                    schedule))
    kept: list[Ticks] = []
    start = time.perf_counter()
    try:
        for batch in batches:
            summary.add(batch.stamps * 1e-9, batch.rows, batch.applied[:, 0])
            if writer is not None:
                writer.write(ticks_batch(batch, with_weights=fxlms is not None))
            if keep_rows:
                kept.append(batch)
            if bar is not None:
                bar.update(plant.ticks * plant.period)
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
    wall = time.perf_counter() - start
    result = SimulationResult(params, ticks * plant.period, wall, summary.figures(),
                              counts=dict(writer.counts) if writer is not None else {},
                              controller=fxlms, transport=transport)
    if keep_rows:
        result.time = np.concatenate([b.stamps for b in kept]) * 1e-9
        result.rows = np.concatenate([b.rows for b in kept])
        applied = np.concatenate([b.applied for b in kept])
        result.steady_torque, result.torque_ripple = applied[:, 0], applied[:, 1]
        result.drive_torque = applied[:, 2]
        result.weights = np.concatenate([b.weights for b in kept])
        result.weights_time = np.concatenate([b.weights_stamps for b in kept]) * 1e-9
    return result


def _write_settings(writer: RigBagWriter, params: RigParameters, control: Control | None,
                    transport: Transport) -> None:
    """The run's settings into the bag (contract.run_config), as a graph's nodes send them,
    at the first tick's time as the recorder writes them."""
    rig, fxlms = run_config.RIG_CONFIG.name, run_config.FXLMS_CONFIG.name
    at = tick_stamp(1, params.sensor_period)
    writer.write_config(rig, run_config.encode(rig, run_config.rig_settings(params)), at)
    if control is not None:
        settings = run_config.fxlms_settings(
            control.config, control.secondary_path.file, transport,
            control.start_time, params.teeth_gear, params.teeth_pinion,
            None if control.weight_map is None else control.weight_map.to_json())
        writer.write_config(fxlms, run_config.encode(fxlms, settings), at)


def _stamps(first: int, n: int, period: float) -> np.ndarray:
    """Stamps [ns] of ticks first..first+n-1 (transport.tick_stamp of each)."""
    return record_stamps(np.arange(first, first + n) * period)


def _sample_batches(plant: Plant, pid: PidSpeedController, fxlms: FxlmsController | None,
                    enable_tick: int, ticks: int, injection: np.ndarray | None,
                    schedule: ProfileSchedule) -> Iterator[Ticks]:
    """Per-sample transport: the compiled closed loop, BATCH_TICKS ticks per call."""
    loop = ClosedLoop(plant, pid, fxlms, enable_tick=enable_tick if fxlms else 0,
                      schedule=schedule)
    n = min(ticks, BATCH_TICKS)
    rows, steady, ripple = np.zeros((n, kn.N_OUT)), np.zeros(n), np.zeros(n)
    drive = np.zeros(n)
    weights = np.zeros((n, len(loop.fxlms.weights)))
    loop.run(rows[:0], steady[:0], ripple[:0], weights[:0])  # compile outside the timing
    for lo in range(0, ticks, BATCH_TICKS):
        m = min(lo + BATCH_TICKS, ticks) - lo
        loop.run(rows[:m], steady[:m], ripple[:m], weights[:m],
                 None if injection is None else injection[lo : lo + m], drive[:m])
        stamps = _stamps(lo + 1, m, plant.period)
        # The ticks whose global index is a multiple of the decimation.
        every = np.nonzero((np.arange(lo, lo + m) + 1) % WEIGHT_DECIMATION == 0)[0]
        yield Ticks(stamps, rows[:m].copy(),
                    np.column_stack([steady[:m], ripple[:m], drive[:m]]),
                    stamps[every], weights[every].copy())


def _block_batches(plant: Plant, pid: PidSpeedController, fxlms: FxlmsController | None,
                   enable_tick: int, block_size: int, ticks: int,
                   injection: np.ndarray | None, schedule: ProfileSchedule
                   ) -> Iterator[Ticks]:
    """Block transport: BlockLoop block by block, records joined as the plant node does."""
    loop = BlockLoop(plant, pid, block_size, fxlms, enable_tick, schedule)
    assembler = TickAssembler(len(fxlms.weights) if fxlms else 0)
    joiner = RecordJoiner()
    per_block = block_size * plant.steps
    batch_ns = BATCH_TICKS * plant.period * 1e9

    def take_in(record: np.ndarray | None) -> None:
        if record is not None:
            assembler.add_ticks(record_stamps(record[:, 0]), record[:, 1 : 1 + kn.N_OUT],
                                record[:, 1 + kn.N_OUT :])

    for b in range(ticks // block_size):
        first = b * block_size + 1
        rows, applied = loop.step(None if injection is None
                                  else injection[b * per_block : (b + 1) * per_block])
        take_in(joiner.add(np.arange(first, first + block_size) * plant.period, rows,
                           applied))
        if fxlms is not None and weights_due(first, first + block_size - 1):
            # The coefficients sent (the FxLMS's mesh-period mean), as the node reports.
            assembler.add_weights(tick_stamp(plant.ticks, plant.period), loop.ripple.weights)
        if assembler.complete - assembler.written >= batch_ns:
            yield assembler.take()
    take_in(joiner.close(loop.applied_now()))
    yield assembler.take(flush=True)


def format_summary(s: dict[str, float]) -> str:
    lines = [
        f"mesh frequency reached  {s['mesh_frequency_hz']:10.3f} Hz",
        f"TE peak-to-peak         {s['transmission_error_pp_m'] * 1e6:10.4f} um",
        f"F_N mean                {s['normal_force_mean_n']:10.2f} N "
        f"(peak-to-peak {s['normal_force_pp_n']:.1f} N)",
        f"friction power loss     {s['friction_loss_mean_w']:10.4f} W (mean)",
        f"steady torque T_s       {s['steady_torque_mean_nm']:10.3f} N m (mean)",
        f"simulated               {s['duration_s']:10.3f} s",
        f"wall time               {s['wall_time_s']:10.3f} s",
        # Significant digits: a run that compiled first (0.0025x) does not read 0.00x.
        f"real-time factor        {s['real_time_factor']:10.3g} x",
    ]
    target = s["target_mesh_frequency_hz"]
    if abs(s["mesh_frequency_hz"] / target - 1.0) > SETPOINT_TOLERANCE:
        lines.append(f"WARNING: the mesh frequency is off the set point {target:g} Hz "
                     "(run too short for the start-up, or the speed is not held)")
    return "\n".join(lines)
