"""Learning a weight map (control.weight_map) over a slow sweep of the offline rig.

The rig holds the lowest speed while the FxLMS converges, then sweeps to the highest at
`rate` [Hz/s of mesh] with the controller on. Per block of BLOCK_PERIODS mesh periods
(by the encoder angle) it takes the error's phasor E_h at each order, the weights W_h
the motor applied (W = w_c - j w_s: the ripple is Re(W exp(j h phi))) and the
controller's table S_h at the block's frequency. The error is E = D + S W, so the
weights that null it are

    W* = W - E / S,

one Newton step from where the adaptation is. A block enters the map only when it has
converged: at every order the residual |E| at least `converged_db` below the
controller's own contribution |S W|. The step then corrects a residual, so a table
error of x % errs the entry by at most x % of that residual (-30 dB at 10 dB and
10 %). The entries of a bin of `bin_width` Hz are averaged; a bin without a converged
block is left out and the map is linear across it; the first and last bins' weights are
held out to the sweep's ends.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.control.weight_map import WeightMap
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies.analysis import block_phasors

BLOCK_PERIODS = 10  # mesh periods per phasor block: 0.1 s at 100 Hz, 0.2 Hz of a 2 Hz/s sweep
CONTROL_START = 0.5  # [s] the PID's start-up before the controller
SETTLE = 1.5  # [s] at the lowest speed before the sweep: 15 time constants at 20 1/s
HOLD_END = 0.5  # [s] at the highest speed after it


@dataclass(frozen=True)
class LearnedMap:
    weight_map: WeightMap
    bins: int  # bins of the sweep
    kept_bins: int  # bins with a converged block, in the map
    blocks: int
    converged_blocks: int
    duration: float  # [s] simulated
    wall_time: float  # [s]


def sweep_profile(low: float, high: float, rate: float) -> tuple[str, float]:
    """The speed profile of the learning sweep and the run's duration [s]."""
    start = CONTROL_START + SETTLE
    sweep = (high - low) / rate
    return f"ramp:{low:g}:{high:g}:{sweep:g}:{start:g}", start + sweep + HOLD_END


def learn_map(params: RigParameters, control: Control, low: float, high: float,
              rate: float = 2.0, bin_width: float = 1.0, converged_db: float = 10.0,
              gains: PidGains | None = None, transport: Transport | None = None,
              sensors: SensorParameters | None = None,
              inverter: InverterParameters | None = None,
              progress: bool = False) -> LearnedMap:
    """Sweep mesh `low` -> `high` Hz at `rate` Hz/s with the controller and learn its map."""
    for name, value in (("rate", rate), ("bin_width", bin_width), ("low", low)):
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f"map learn: {name} = {value!r} must be finite > 0")
    if not (math.isfinite(high) and high > low):
        raise ParameterError(f"map learn: the sweep's end {high!r} Hz must be above its "
                             f"start {low:g} Hz")
    if not (math.isfinite(converged_db) and converged_db >= 0):
        raise ParameterError(f"map learn: converged_db = {converged_db!r} must be >= 0 dB")
    profile, duration = sweep_profile(low, high, rate)
    run = dataclasses.replace(params, mesh_frequency=low, speed_profile=profile,
                              load_profile="")
    control = dataclasses.replace(control, start_time=CONTROL_START, weight_map=None)
    result = simulate(run, duration, gains, progress=progress, control=control,
                      transport=transport, sensors=sensors, inverter=inverter)
    fx = result.controller
    assert fx is not None and result.rows is not None and result.weights is not None
    orders = tuple(int(h) for h in fx.harmonics)
    teeth = params.teeth_gear
    theta = result.rows[:, kn.O_POS + 1]
    errors = ErrorSource(fx.config.error_signal, run).of_rows(result.rows)
    whole, block, count, (error,) = block_phasors(theta, teeth, [errors], orders,
                                                  BLOCK_PERIODS)
    time = np.bincount(block, result.time[whole]) / count
    speed = np.bincount(block, result.rows[whole, kn.O_VEL + 1]) / count
    mesh = teeth * speed / (2 * math.pi)
    applied = np.column_stack([np.interp(time, result.weights_time, column)
                               for column in result.weights.T])
    table = fx.table_re + 1j * fx.table_im  # the controller's own model of S
    best = np.empty_like(error)
    converged = time > CONTROL_START
    for i, h in enumerate(orders):
        s = (np.interp(h * mesh, fx.table_f, table.real)
             + 1j * np.interp(h * mesh, fx.table_f, table.imag))
        w = applied[:, 2 * i] - 1j * applied[:, 2 * i + 1]
        best[:, i] = w - error[:, i] / s
        converged &= np.abs(error[:, i]) <= 10 ** (-converged_db / 20) * np.abs(s * w)
    edges = np.arange(low, high + bin_width / 2, bin_width)
    rows, freqs = [], []
    for lo, hi in itertools.pairwise(edges):
        take = converged & (mesh >= lo) & (mesh < hi)
        if np.any(take):
            mean = best[take].mean(axis=0)
            freqs.append(float(np.mean(mesh[take])))
            rows.append(np.column_stack([mean.real, -mean.imag]).ravel())
    kept = len(rows)
    if len(rows) >= 2:  # held out to the sweep's ends, which the bins' means fall inside
        if freqs[0] > low:
            freqs.insert(0, float(low))
            rows.insert(0, rows[0])
        if freqs[-1] < high:
            freqs.append(float(high))
            rows.append(rows[-1])
    if len(rows) < 2:
        raise ParameterError(
            f"map learn: only {kept} of {len(edges) - 1} bins converged within "
            f"{converged_db:g} dB; sweep slower (--rate) or lower --converged-db")
    weight_map = WeightMap(fx.config.error_signal, orders, np.array(freqs), np.array(rows),
                           float(params.load_torque), source="learned")
    return LearnedMap(weight_map, len(edges) - 1, kept, len(time),
                      int(np.count_nonzero(converged)), result.duration, result.wall_time)
