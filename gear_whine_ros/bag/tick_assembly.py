"""Per-tick bag records from record blocks and the FxLMS weights, in order.

The plant's record blocks (transport.RECORD_COLUMNS: a tick's kernel row and what was
applied from it on) come in order; the FxLMS weights, stamped with the tick they
follow, come from another node and may arrive after that tick. `TickAssembler` hands
out the ticks `hold_ns` behind the newest one (with the weights that belong to them),
counts weights that came later than that, and ticks skipped in the blocks (a block
lost on its way). The offline runner and the recorder node build their bags through
it, so both hold the same records for the same blocks; `tick_batch` is the one
mapping from a kernel row to the bag's topics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_whine_ros.bag.tick_batch import TickBatch
from gear_whine_ros.contract.topics import (
    ENCODER,
    GEAR_ANGULAR_ACCEL,
    GEAR_BEARING_IMU,
    MESH,
    PINION_ANGULAR_ACCEL,
    PINION_BEARING_IMU,
)
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.row_fields import ROW_FIELDS, columns


@dataclass(frozen=True)
class Ticks:
    """Complete ticks: stamps [ns], kernel rows, applied (T_s, u, M_d), FxLMS weights."""

    stamps: np.ndarray  # (N,) int64
    rows: np.ndarray  # (N, N_OUT)
    applied: np.ndarray  # (N, 3) [N m]
    weights_stamps: np.ndarray  # (M,) int64, among the ticks' stamps
    weights: np.ndarray  # (M, K)

    def __len__(self) -> int:
        return len(self.stamps)


def tick_batch(stamps: np.ndarray, rows: np.ndarray, steady: np.ndarray, ripple: np.ndarray,
               drive: np.ndarray, weights: np.ndarray | None = None,
               weights_stamps: np.ndarray | None = None) -> TickBatch:
    """The bag's messages of ticks from the kernel's rows (physics.kernel.sample_period)."""
    return TickBatch(
        time_ns=stamps,
        position=rows[:, ROW_FIELDS[ENCODER.name][0].columns],
        velocity=rows[:, ROW_FIELDS[ENCODER.name][1].columns],
        gear_bearing_accel=rows[:, columns(GEAR_BEARING_IMU.name)],
        pinion_bearing_accel=rows[:, columns(PINION_BEARING_IMU.name)],
        gear_angular_accel=rows[:, columns(GEAR_ANGULAR_ACCEL.name)[0]],
        pinion_angular_accel=rows[:, columns(PINION_ANGULAR_ACCEL.name)[0]],
        steady_torque=steady,
        torque_ripple=ripple,
        drive_torque=drive,
        mesh=rows[:, columns(MESH.name)],
        weights=weights,
        weights_time_ns=weights_stamps,
    )


def ticks_batch(ticks: Ticks, with_weights: bool) -> TickBatch:
    a = ticks.applied
    weights = (ticks.weights, ticks.weights_stamps) if with_weights else (None, None)
    return tick_batch(ticks.stamps, ticks.rows, a[:, 0], a[:, 1], a[:, 2], *weights)


def record_stamps(times: np.ndarray) -> np.ndarray:
    """Stamps [ns] of a block's time column [s] (transport.stamp_ns for each)."""
    return np.round(np.asarray(times) * 1e9).astype(np.int64)


class _Stream:
    """Rows of one kind in stamp order: (stamps, values) pieces."""

    def __init__(self, width: int) -> None:
        self.stamps: list[np.ndarray] = []
        self.values: list[np.ndarray] = []
        self.width = width
        self.last = -1  # [ns] the latest stamp taken in

    def add(self, stamps: np.ndarray, values: np.ndarray) -> int:
        """Append a copy (the caller may reuse its arrays); how many were new."""
        stamps = np.asarray(stamps, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64).reshape(len(stamps), self.width)
        if len(stamps) and stamps[0] <= self.last:  # a repeat or an older block: already had
            keep = stamps > self.last
            stamps, values = stamps[keep], values[keep]
        if len(stamps):
            self.stamps.append(stamps.copy())
            self.values.append(values.copy())
            self.last = int(stamps[-1])
        return len(stamps)

    def take(self, upto: int) -> tuple[np.ndarray, np.ndarray]:
        """Everything up to the stamp `upto`; the rest stays."""
        if not self.stamps:
            return np.zeros(0, np.int64), np.zeros((0, self.width))
        stamps, values = np.concatenate(self.stamps), np.concatenate(self.values)
        cut = int(np.searchsorted(stamps, upto, side="right"))
        self.stamps = [stamps[cut:]] if cut < len(stamps) else []
        self.values = [values[cut:]] if cut < len(stamps) else []
        return stamps[:cut], values[:cut]


class TickAssembler:
    """Ticks and their weights, handed out in order; see the module docstring."""

    def __init__(self, n_weights: int = 0, hold_ns: int = 0, period_ns: int = 0) -> None:
        self.hold_ns = hold_ns
        self.period_ns = period_ns  # between ticks, to count skipped ones (0: don't)
        self.ticks = _Stream(kn.N_OUT + 3)
        self.weights = _Stream(max(n_weights, 1))
        self.n_weights = n_weights
        self.written = -1  # [ns] the last tick handed out
        self.lost_ticks = 0  # ticks missing between the blocks taken in
        self.lost_weights = 0  # weights that came after their tick was handed out

    @property
    def complete(self) -> int:
        """[ns] the latest tick taken in (-1 before the first)."""
        return self.ticks.last

    def add_ticks(self, stamps: np.ndarray, rows: np.ndarray, applied: np.ndarray) -> None:
        stamps = np.asarray(stamps, dtype=np.int64)
        if self.period_ns and self.ticks.last >= 0 and len(stamps):
            gap = round((int(stamps[0]) - self.ticks.last) / self.period_ns) - 1
            self.lost_ticks += max(gap, 0)
        self.ticks.add(stamps, np.column_stack([rows, applied]))

    def expect_weights(self, n: int) -> None:
        """Weights of n columns will come (a recorder learns n from the first message)."""
        if self.n_weights not in (0, n):
            raise ValueError(f"weights have {self.n_weights} columns, not {n}")
        self.n_weights = n
        self.weights.width = n

    def add_weights(self, stamp: int, weights: np.ndarray) -> None:
        if not self.n_weights:
            return
        if stamp <= self.written:
            self.lost_weights += 1
            return
        self.weights.add(np.array([stamp]), np.asarray(weights)[None, :])

    def take(self, flush: bool = False, upto: int | None = None) -> Ticks:
        """The ticks `hold_ns` behind the newest and up to `upto` [ns] if given (all of
        them with `flush`)."""
        if flush:
            upto = self.ticks.last
        else:
            held = self.ticks.last - self.hold_ns
            upto = held if upto is None else min(upto, held)
        stamps, values = self.ticks.take(upto)
        last = int(stamps[-1]) if len(stamps) else self.written
        w_stamps, w = self.weights.take(max(last, upto))
        inside = np.isin(w_stamps, stamps)  # weights of a lost tick have no place
        self.lost_weights += int(np.count_nonzero(~inside))
        self.written = max(self.written, last)
        return Ticks(stamps, values[:, : kn.N_OUT], values[:, kn.N_OUT :],
                     w_stamps[inside], w[inside][:, : self.n_weights])
