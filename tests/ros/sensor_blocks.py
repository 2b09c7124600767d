"""Sensor blocks for node tests: rows laid out as transport.SENSOR_COLUMNS, serialized."""

from __future__ import annotations

import numpy as np

from gear_whine_ros.rig.transport import SAMPLE_ROWS, SENSOR_COLUMNS
from gear_whine_ros.ros.block_wire import BlockWire

WIRE = BlockWire(SAMPLE_ROWS, SENSOR_COLUMNS)
PERIOD = 1e-4  # [s] 10 kHz


def sensor_block(first_tick: int, **columns: np.ndarray) -> bytes:
    """Ticks first_tick.. with the named columns set (the rest zero), as the plant sends
    them; the block's length is that of the columns."""
    n = len(next(iter(columns.values())))
    rows = np.zeros((n, len(SENSOR_COLUMNS)))
    rows[:, 0] = np.arange(first_tick, first_tick + n) * PERIOD
    for name, values in columns.items():
        rows[:, SENSOR_COLUMNS.index(name)] = values
    return WIRE.encode(rows)
