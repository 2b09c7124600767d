"""How samples and commands travel between the plant and its controllers (no ROS).

Two transports, chosen by the `transport` and `block_size` parameters that every node
of the graph and `gear-whine simulate` share (the same options mean the same samples):

* ``blocks`` (the default): the plant samples at `sensor_rate` and sends the samples
  in blocks of `block_size` (/rig/sensor_block), as a DAQ streams them. The PID
  answers each block once (a speed loop at sensor_rate / block_size) with the steady
  torque; the FxLMS answers with harmonic coefficients (/drive/ripple_coefficients),
  and the motor synthesises its torque ripple from them at every physics step from
  its own angle, as a traction inverter injecting harmonic torque does at its PWM
  rate. The commands answering a block hold from its last sample on.
* ``samples``: every sample goes to the controllers alone (a block of one), they answer
  each one and the ripple is a torque sample held over the next period: the paper's
  timing, block size 1 for the control (block_size plays no part).

Every block message is a std_msgs/Float64MultiArray laid out as ros2_control's
command arrays are, with a time column (this module is the one description of it):

    layout.dim[0]: label = the rows' kind ("sample" or "order"), size = rows,
                   stride = rows * columns
    layout.dim[1]: label = the column names, comma-separated, size = stride = columns
    layout.data_offset = 0;  data = the rows one after the other (row-major)

and the first column is `time` [s of simulation time]; a message's stamp [ns] is
round(time * 1e9), as the plant computes its stamps.

* /rig/sensor_block, rows "sample": `time` = the sample instant, then the sampled
  sensors and the mesh ground truth (SENSOR_COLUMNS: the kernel's output row).
* /rig/record_block, rows "sample": the same, plus what the motor applied from each
  sample instant on: steady torque T_s, ripple u, M_d = T_s + u [N m]
  (RECORD_COLUMNS); sent once the commands answering the block are known (after the
  next block), in batches, for the recorder: the bag's ticks, whatever the transport.
* /drive/ripple_coefficients, rows "order": from `time` on (the last sample of the
  block they answer) the motor applies u = clip(gain * sum_h w_cos cos(h phi) +
  w_sin sin(h phi), +-limit), phi = phase_teeth * angle of joint phase_joint
  (JOINT_NAMES index; the FxLMS refers to the gear's encoder angle, z_g theta_g).
  time, phase_joint, phase_teeth, limit and gain are the same in every row.
* /drive/ripple_samples, rows "sample": a torque ripple [N m] held from `time` on
  until the next row (what a drive applies from its frames); the first row's time is
  the last sample of the block the message answers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gear_whine_ros.contract.topics import JOINT_NAMES, MESH_FIELDS
from gear_whine_ros.core.options import check, from_mapping, spec
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.motor import MAX_ORDER, HarmonicRipple, HeldRipple
from gear_whine_ros.physics.parameters import MAX_TEETH

TRANSPORTS = ("blocks", "samples")
WEIGHT_DECIMATION = 10  # /fxlms/weights: about one per ten ticks


@dataclass(frozen=True)
class Transport:
    """How the graph (and the offline runner) moves samples and commands."""

    transport: str = spec("blocks", "-", "blocks: samples in blocks of block_size, the "
                           "PID once per block, the ripple synthesised by the motor from "
                           "harmonic coefficients (real time at 10 kHz); samples: a message "
                           "per sample and a held ripple sample per period (the paper's "
                           "timing)", "chosen", choices=TRANSPORTS)
    block_size: int = spec(20, "samples", "blocks transport: samples per "
                            "/rig/sensor_block, the control period (a 500 Hz speed loop at "
                            "10 kHz)", "measured: 10 kHz in real time here with the fewest "
                            "late blocks (bench/graph.py)", low=1, high=1000)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))

    @property
    def blocks(self) -> bool:
        return self.transport == "blocks"

    @property
    def control_block(self) -> int:
        """Samples per controller answer: block_size with blocks, 1 with samples."""
        return self.block_size if self.blocks else 1

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], origin: str = "configuration"
                     ) -> Transport:
        """Built from a parameter file's section (options.from_mapping)."""
        return from_mapping(cls, values, origin)


# ------------------------------------------------------------------- column layouts

def _row_columns() -> tuple[str, ...]:
    """Names of the kernel's output row, in its order (physics.kernel.sample_period)."""
    joints = JOINT_NAMES
    columns = (*(f"position_{j}" for j in joints), *(f"velocity_{j}" for j in joints),
               *(f"angular_acceleration_{j}" for j in joints),
               "gear_bearing_accel_x", "gear_bearing_accel_y",
               "pinion_bearing_accel_x", "pinion_bearing_accel_y", *MESH_FIELDS)
    assert len(columns) == kn.N_OUT
    return columns


ROW_COLUMNS = _row_columns()
SENSOR_COLUMNS = ("time", *ROW_COLUMNS)
APPLIED = ("steady_torque", "torque_ripple", "drive_torque")
RECORD_COLUMNS = (*SENSOR_COLUMNS, *APPLIED)
COEFFICIENT_COLUMNS = ("time", "phase_joint", "phase_teeth", "limit", "gain", "order",
                       "w_cos", "w_sin")
RIPPLE_SAMPLE_COLUMNS = ("time", "torque_ripple")
SAMPLE_ROWS, ORDER_ROWS = "sample", "order"


def stamp_ns(time_s: float) -> int:
    """The stamp [ns] of a block time [s] (the plant's round(k T 1e9))."""
    return round(time_s * 1e9)


def tick_stamp(k: int, period: float) -> int:
    """The stamp [ns] of tick k (from 1, at k T), as every node and the offline runner
    compute it."""
    return stamp_ns(k * period)


def weights_due(first_tick: int, last_tick: int, every: int = WEIGHT_DECIMATION) -> bool:
    """True when ticks first..last (from 1) hold a multiple of `every`: the block after
    which /fxlms/weights is recorded (one per `every` ticks, at block ends)."""
    return last_tick // every > (first_tick - 1) // every


def coefficient_rows(ripple: HarmonicRipple) -> np.ndarray:
    """A /drive/ripple_coefficients message's data as rows (COEFFICIENT_COLUMNS)."""
    out = np.empty((len(ripple.orders), len(COEFFICIENT_COLUMNS)))
    out[:, :5] = (ripple.time, ripple.joint, ripple.teeth, ripple.limit, ripple.gain)
    out[:, 5] = ripple.orders
    out[:, 6] = ripple.weights[0::2]
    out[:, 7] = ripple.weights[1::2]
    return out


def harmonic_from_rows(rows: np.ndarray) -> HarmonicRipple:
    """Read and check a /drive/ripple_coefficients message; ValueError says what is wrong.

    Checked with plain floats: a block's command is a handful of numbers, and the
    plant reads one per block.
    """
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != len(COEFFICIENT_COLUMNS) or len(rows) == 0:
        raise ValueError(f"need (orders, {len(COEFFICIENT_COLUMNS)}) rows, got {rows.shape}")
    table = rows.tolist()
    head = table[0][:5]
    if any(row[:5] != head for row in table):
        raise ValueError("time, phase_joint, phase_teeth, limit, gain differ between rows")
    if not all(math.isfinite(v) for row in table for v in row):
        raise ValueError("non-finite value")
    time, joint, teeth, limit, gain = head
    orders = [row[5] for row in table]
    if joint not in range(len(JOINT_NAMES)):
        raise ValueError(f"phase_joint {joint:g} is not a joint index 0-{len(JOINT_NAMES) - 1}")
    if not (teeth.is_integer() and 1 <= teeth <= MAX_TEETH):
        raise ValueError(f"phase_teeth {teeth:g} is not a tooth count 1-{MAX_TEETH}")
    if not (limit > 0 and time >= 0 and 0.0 <= gain <= 1.0):
        raise ValueError("need limit > 0, time >= 0 and gain in [0, 1]")
    if not (all(h.is_integer() and 1 <= h <= MAX_ORDER for h in orders)
            and len(set(orders)) == len(orders)):
        raise ValueError(f"orders must be distinct integers 1-{MAX_ORDER}")
    return HarmonicRipple(time, np.array(orders, dtype=np.int64),
                          np.ascontiguousarray(rows[:, 6:8]).ravel(), int(joint), teeth, gain,
                          limit)


def held_from_rows(rows: np.ndarray) -> HeldRipple:
    """Read and check a /drive/ripple_samples message; ValueError says what is wrong."""
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != len(RIPPLE_SAMPLE_COLUMNS) or len(rows) == 0:
        raise ValueError(f"need (samples, {len(RIPPLE_SAMPLE_COLUMNS)}) rows, got {rows.shape}")
    if not np.all(np.isfinite(rows)):
        raise ValueError("non-finite value")
    if np.any(np.diff(rows[:, 0]) <= 0) or rows[0, 0] < 0:
        raise ValueError("times must be >= 0 and increase")
    return HeldRipple(rows[:, 0].copy(), rows[:, 1].copy())


def held_stamp(ripple: HeldRipple) -> int:
    """The stamp of the block a ripple-samples message answers: its first row's time."""
    return stamp_ns(float(ripple.time[0]))


class RecordJoiner:
    """A block's samples joined with the torques applied from each of its ticks on.

    Integrating a block gives its rows and what was applied from the start of each of
    its periods: the ticks before its samples, by one. The torque applied from a
    block's last sample on is known only once the next block starts, so a block's
    record comes out with the next one (`add`), the run's last with `close`.
    """

    def __init__(self) -> None:
        self.pending: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, times: np.ndarray, rows: np.ndarray, applied: np.ndarray
            ) -> np.ndarray | None:
        """A block just integrated: sample `times` [s], its rows, applied (n, 3) from the
        start of each period; the previous block's record (RECORD_COLUMNS) if any."""
        out = self._joined(applied[0]) if self.pending is not None else None
        self.pending = (np.asarray(times, dtype=float), rows.copy(), applied[1:].copy())
        return out

    def close(self, applied_now: tuple[float, float, float]) -> np.ndarray | None:
        """The last block's record, with what the last commands apply from its end on."""
        if self.pending is None:
            return None
        out = self._joined(np.asarray(applied_now, dtype=float))
        self.pending = None
        return out

    def _joined(self, last_applied: np.ndarray) -> np.ndarray:
        times, rows, applied = self.pending
        return np.column_stack([times, rows, np.vstack([applied, last_applied])])


def layouts_markdown_table() -> str:
    """The README's table of the block layouts (markdown), from the column tuples."""
    layouts = (("/rig/sensor_block", SAMPLE_ROWS, SENSOR_COLUMNS),
               ("/rig/record_block", SAMPLE_ROWS, RECORD_COLUMNS),
               ("/drive/ripple_coefficients, /fxlms/coefficients", ORDER_ROWS,
                COEFFICIENT_COLUMNS),
               ("/drive/ripple_samples", SAMPLE_ROWS, RIPPLE_SAMPLE_COLUMNS))
    lines = ["| topic | dim[0] (rows) | dim[1] (columns, in order) |", "|---|---|---|"]
    for topic, rows, columns in layouts:
        names = ", ".join(f"`{c}`" for c in columns)
        lines.append(f"| `{topic}` | `{rows}` | {names} |")
    return "\n".join(lines) + "\n"
