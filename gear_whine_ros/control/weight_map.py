"""A learned weight map: the FxLMS's converged weights per mesh frequency (no ROS).

In a run-up the disturbance's order phasors turn with the speed, and an adaptive filter
of time constant tau lags them (docs/studies.md, run-ups). The weights
that cancel them, though, are a function of the speed (and the load), the same in every
run. The map holds them, learned once over a slow sweep (studies.map_learning); the FxLMS
adds the map's weights at its filtered speed to its adapted ones (control.fxlms,
fxlms_update), so the adaptation only trims what the map leaves: map-based feed-forward
as in active engine mounts and ANC of engine orders (Hausberg et al.; Elliott, Signal
Processing for Active Control, 2001, ch. 3).

File: CSV with `#` header lines naming the error signal, the orders, the load torque it
was learned at and the units, then the columns mesh_frequency_hz, w_cos_1, w_sin_1, ...
[N m] (the weights of the reference cos, sin of h z_g theta_g), one row per speed bin,
frequencies increasing. Between rows the weights are linear; the map must cover the
run's whole speed range. Everything is checked at load: a clear error names the line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.core.errors import InputFileError

FREQUENCY_COLUMN = "mesh_frequency_hz"
RANGE_SLACK = 0.01  # a run may reach this share beyond the map's ends (the PID's wobble)


def weight_columns(orders: tuple[int, ...]) -> tuple[str, ...]:
    """The weight columns of these orders, as control.fxlms.weight_fields names them."""
    return tuple(f"w_{kind}_{h}" for h in orders for kind in ("cos", "sin"))


@dataclass(frozen=True)
class WeightMap:
    """Weights [N m] per mesh frequency [Hz] of one error signal's FxLMS."""

    error_signal: str
    orders: tuple[int, ...]
    frequency: np.ndarray  # (N,) [Hz], increasing
    weights: np.ndarray  # (N, 2 orders) [N m], the columns of weight_columns
    load_torque: float  # [N m] the load it was learned at
    source: str = ""

    def __post_init__(self) -> None:
        f, w = np.asarray(self.frequency, dtype=float), np.asarray(self.weights, dtype=float)
        where = self.source or "weight map"
        if f.ndim != 1 or len(f) < 2 or not np.all(np.isfinite(f)) or np.any(np.diff(f) <= 0):
            raise InputFileError(f"{where}: needs at least 2 rows of finite, increasing "
                                 f"{FREQUENCY_COLUMN}")
        if np.any(f <= 0):
            raise InputFileError(f"{where}: {FREQUENCY_COLUMN} must be > 0 Hz")
        if w.shape != (len(f), 2 * len(self.orders)) or not np.all(np.isfinite(w)):
            raise InputFileError(f"{where}: needs {2 * len(self.orders)} finite weight "
                                 f"columns per row ({', '.join(weight_columns(self.orders))})")
        if not math.isfinite(self.load_torque):
            raise InputFileError(f"{where}: load_torque must be finite [N m]")

    def at(self, frequency: float | np.ndarray) -> np.ndarray:
        """The weights at mesh frequencies [Hz] (linear, held at the ends)."""
        f = np.atleast_1d(np.asarray(frequency, dtype=float))
        return np.column_stack([np.interp(f, self.frequency, column)
                                for column in self.weights.T])

    def require(self, error_signal: str, orders: tuple[int, ...],
                mesh_range: tuple[float, float]) -> None:
        """Refuse a map of another signal or other orders, or one that misses the run's
        speed range [Hz]."""
        where = self.source or "weight map"
        if error_signal != self.error_signal:
            raise InputFileError(f"{where}: learned for {self.error_signal}, the FxLMS's "
                                 f"error signal is {error_signal}")
        if tuple(orders) != self.orders:
            raise InputFileError(f"{where}: holds orders {list(self.orders)}, the FxLMS "
                                 f"controls {list(orders)}")
        lo, hi = mesh_range
        slack = RANGE_SLACK * (self.frequency[-1] - self.frequency[0])
        if lo < self.frequency[0] - slack or hi > self.frequency[-1] + slack:
            raise InputFileError(
                f"{where}: covers mesh {self.frequency[0]:.1f}-{self.frequency[-1]:.1f} Hz, the "
                f"run reaches {lo:g}-{hi:g} Hz (learn one over it: gear-whine map learn)")

    def to_json(self) -> dict:
        """The map as the bag's /fxlms/config records it (contract.run_config)."""
        return {"error_signal": self.error_signal, "orders": list(self.orders),
                "load_torque": self.load_torque,
                "columns": [FREQUENCY_COLUMN, *weight_columns(self.orders)],
                "rows": np.column_stack([self.frequency, self.weights]).tolist()}

    def write(self, path: str | Path) -> Path:
        """Write the CSV file (see the module docstring)."""
        path = Path(path)
        lines = [f"# error_signal: {self.error_signal}",
                 f"# orders: {' '.join(map(str, self.orders))}",
                 f"# load_torque: {self.load_torque:.12g}",
                 f"# units: {FREQUENCY_COLUMN} Hz, weights N m",
                 ",".join([FREQUENCY_COLUMN, *weight_columns(self.orders)])]
        lines += [",".join(f"{v:.12g}" for v in (f, *row))
                  for f, row in zip(self.frequency, self.weights, strict=True)]
        try:
            path.write_text("\n".join(lines) + "\n")
        except OSError as exc:
            raise InputFileError(f"cannot write the weight map {path}: "
                                 f"{exc.strerror or exc}") from None
        return path


def load_weight_map(path: str | Path) -> WeightMap:
    """Read a weight-map CSV; an InputFileError names what is wrong and where."""
    path = Path(path)
    where = f"weight map {path}"
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{where}: cannot read ({exc})") from None
    header: dict[str, str] = {}
    columns: list[str] | None = None
    rows: list[list[float]] = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                header[key.strip()] = value.strip()
            continue
        cells = [c.strip() for c in line.split(",")]
        if columns is None:
            columns = cells
            continue
        if len(cells) != len(columns):
            raise InputFileError(f"{where}: line {number} has {len(cells)} values for "
                                 f"{len(columns)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise InputFileError(f"{where}: line {number} holds a value that is not a "
                                 "number") from None
    for key in ("error_signal", "orders", "load_torque"):
        if key not in header:
            raise InputFileError(f"{where}: missing '# {key}: ...' line")
    try:
        orders = tuple(int(h) for h in header["orders"].split())
        load = float(header["load_torque"])
    except ValueError:
        raise InputFileError(f"{where}: '# orders' must be integers and '# load_torque' a "
                             "number [N m]") from None
    if not orders:
        raise InputFileError(f"{where}: '# orders' names none")
    expected = [FREQUENCY_COLUMN, *weight_columns(orders)]
    if columns != expected:
        raise InputFileError(f"{where}: columns must be {','.join(expected)} (units Hz and "
                             f"N m), got {','.join(columns or [])}")
    data = np.asarray(rows, dtype=float).reshape(-1, len(expected))
    return WeightMap(header["error_signal"], orders, data[:, 0], data[:, 1:], load,
                     source=where)
