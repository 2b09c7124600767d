"""Per-tick bag records from blocks: sensor rows, applied torques and weights, paired.

The plant sends the sampled rows of ticks k..k+n-1 and, separately, what the motor
applied from each of ticks k-1..k+n-2 on (the torques that answer a block are known
only after it): tick k of the bag needs both. `TickAssembler` pairs them by stamp as
they come (in order per stream, the streams in any order relative to each other) and
hands out the ticks that are complete; a tick that one stream skipped is counted as
lost once the other stream has passed it. FxLMS weights, stamped with the tick they
follow, come from another node and may arrive after that tick: ticks are handed out
`hold_ns` behind the newest complete one, and weights later than that are counted
as lost. The offline runner and the recorder node
build their bags through it, so both hold the same records for the same blocks.
`tick_batch` is the one mapping from a kernel row to the bag's topics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_whine_ros.bag.rig_bag import TickBatch
from gear_whine_ros.physics import kernel as kn

MESH = slice(kn.O_MESH, kn.N_OUT)


@dataclass(frozen=True)
class Ticks:
    """Complete ticks: stamps [ns], kernel rows, applied (T_s, u, M_d), FxLMS weights."""

    stamps: np.ndarray  # (N,) int64
    rows: np.ndarray  # (N, N_OUT)
    applied: np.ndarray  # (N, 3) [N m]
    weights_stamps: np.ndarray  # (M,) int64, within the ticks' stamps
    weights: np.ndarray  # (M, K)

    def __len__(self) -> int:
        return len(self.stamps)


def tick_batch(stamps: np.ndarray, rows: np.ndarray, steady: np.ndarray, ripple: np.ndarray,
               drive: np.ndarray, weights: np.ndarray | None = None,
               weights_stamps: np.ndarray | None = None) -> TickBatch:
    """The bag's messages of ticks from the kernel's rows (physics.kernel.sample_period)."""
    return TickBatch(
        time_ns=stamps,
        position=rows[:, kn.O_POS : kn.O_POS + 4],
        velocity=rows[:, kn.O_VEL : kn.O_VEL + 4],
        gear_bearing_accel=rows[:, kn.O_ACC : kn.O_ACC + 2],
        pinion_bearing_accel=rows[:, kn.O_ACC + 2 : kn.O_ACC + 4],
        gear_angular_accel=rows[:, kn.O_ALPHA + 1],
        pinion_angular_accel=rows[:, kn.O_ALPHA + 2],
        steady_torque=steady,
        torque_ripple=ripple,
        drive_torque=drive,
        mesh=rows[:, MESH],
        weights=weights,
        weights_time_ns=weights_stamps,
    )


def ticks_batch(ticks: Ticks, with_weights: bool) -> TickBatch:
    a = ticks.applied
    weights = (ticks.weights, ticks.weights_stamps) if with_weights else (None, None)
    return tick_batch(ticks.stamps, ticks.rows, a[:, 0], a[:, 1], a[:, 2], *weights)


class _Stream:
    """Blocks of one kind, in stamp order: (stamps, values) pieces."""

    def __init__(self, width: int) -> None:
        self.stamps: list[np.ndarray] = []
        self.values: list[np.ndarray] = []
        self.width = width
        self.last = -1  # [ns] the latest stamp seen

    def add(self, stamps: np.ndarray, values: np.ndarray) -> None:
        """Append a copy of a block (the caller may reuse its arrays)."""
        stamps = np.asarray(stamps, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64).reshape(len(stamps), self.width)
        if len(stamps) and stamps[0] <= self.last:  # a repeat or an older block: already had
            keep = stamps > self.last
            stamps, values = stamps[keep], values[keep]
        if len(stamps):
            self.stamps.append(stamps.copy())
            self.values.append(values.copy())
            self.last = int(stamps[-1])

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
    """Pairs sensor rows and applied torques by tick; see the module docstring."""

    def __init__(self, n_weights: int = 0, hold_ns: int = 0) -> None:
        self.hold_ns = hold_ns
        self.sensors = _Stream(kn.N_OUT)
        self.applied = _Stream(3)
        self.weights = _Stream(max(n_weights, 1))
        self.n_weights = n_weights
        self.first = -1  # [ns] the first tick with rows, stamps of applied before it unused
        self.lost_sensors = 0  # ticks with applied torques but no rows
        self.lost_applied = 0  # ticks with rows but no applied torques
        self.written = -1  # [ns] the last tick handed out
        self.lost_weights = 0  # weights that came after their tick was handed out

    def add_sensors(self, stamps: np.ndarray, rows: np.ndarray) -> None:
        if self.first < 0 and len(stamps):
            self.first = int(stamps[0])
        self.sensors.add(stamps, rows)

    def add_applied(self, stamps: np.ndarray, applied: np.ndarray) -> None:
        self.applied.add(stamps, applied)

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

    @property
    def complete(self) -> int:
        """[ns] the latest tick both streams have reached (-1 before the first)."""
        return min(self.sensors.last, self.applied.last)

    def take(self, flush: bool = False) -> Ticks:
        """The complete ticks so far (all of them with `flush`: nothing more will come)."""
        upto = (max(self.sensors.last, self.applied.last) if flush
                else self.complete - self.hold_ns)
        s_stamps, rows = self.sensors.take(upto)
        a_stamps, applied = self.applied.take(upto)
        a_keep = a_stamps >= self.first  # torques applied before the first sample (t = 0)
        a_stamps, applied = a_stamps[a_keep], applied[a_keep]
        common, i_s, i_a = np.intersect1d(s_stamps, a_stamps, assume_unique=True,
                                          return_indices=True)
        self.lost_applied += len(s_stamps) - len(common)
        self.lost_sensors += len(a_stamps) - len(common)
        last = int(common[-1]) if len(common) else self.written
        w_stamps, w = self.weights.take(max(last, upto))
        inside = np.isin(w_stamps, common)  # weights of a lost tick have no place
        self.lost_weights += int(np.count_nonzero(~inside))
        w_stamps, w = w_stamps[inside], w[inside]
        self.written = max(self.written, last)
        return Ticks(common, rows[i_s], applied[i_a], w_stamps, w[:, : self.n_weights])
