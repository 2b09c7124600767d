"""The offline closed loop of plant, PID and FxLMS, compiled: many ticks per call.

Calling the kernel once per tick from Python costs more than the tick itself
(dispatch, the controllers in Python); running whole chunks of ticks in one compiled
call keeps the offline runner near the kernel's own speed. The controllers are the
same compiled updates their Python classes use (control.pid, control.fxlms).

Timing of tick k: the plant integrates one period under M_d = T_s + y held from the
previous tick, samples its sensors into rows[k]; the PID answers T_s (steady[k]) and
the FxLMS y (ripple[k]), plus an optional injected torque extra[k] (identification),
all commanded over the next period; drive[k] is the M_d the inverter applies from t_k on
(T_s + y with the ideal motor). With profiles (physics.profiles) the load torque of each
period is its value at the period's start, the PID's set point its value at the tick.
"""

from __future__ import annotations

import numpy as np

from gear_whine_ros.contract.error_signals import SIGNALS
from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import (
    N_COEF,
    N_STATUS,
    S_ENABLED,
    FxlmsController,
    applied_weights,
    fxlms_update,
)
from gear_whine_ros.control.mesh_force_estimator import MeshForceEstimator, estimate_sample
from gear_whine_ros.control.pid import (
    C_FF,
    C_SETPOINT,
    S_OUTPUT,
    PidSpeedController,
    pid_update,
)
from gear_whine_ros.core.jit import kernel_jit
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.plant import Plant
from gear_whine_ros.physics.profiles import ProfileSchedule
from gear_whine_ros.physics.sensors import N_NOISE, measure_rows


@kernel_jit
def run_loop(y: np.ndarray, daq: np.ndarray, steps: int, h: float, p: np.ndarray,
             kx: np.ndarray, kc: np.ndarray, kz: np.ndarray, work: np.ndarray,
             pid_c: np.ndarray, pid_s: np.ndarray, fx_c: np.ndarray, fx_h: np.ndarray,
             tf: np.ndarray, tre: np.ndarray, tim: np.ndarray, mf: np.ndarray,
             mw: np.ndarray, fx_w: np.ndarray, fx_s: np.ndarray, error_col: int,
             enable_at: int, first_tick: int,
             hold: np.ndarray, extra: np.ndarray, rows: np.ndarray, steady: np.ndarray,
             ripple: np.ndarray, weights: np.ndarray, sensors_on: bool, sen_c: np.ndarray,
             sen_s: np.ndarray, noise: np.ndarray, mc: np.ndarray, ms: np.ndarray,
             drive: np.ndarray, load: np.ndarray, setpoint: np.ndarray,
             feedforward: np.ndarray, est_c: np.ndarray, est_s: np.ndarray,
             est_in: np.ndarray) -> int:
    """len(rows) ticks of plant + PID + FxLMS (see the module docstring for the timing);
    with `sensors_on` each row goes through the sensors (physics.sensors) first; load[k]
    is M_L over tick k's period, setpoint[k] the PID's set point at its end and
    feedforward[k] its feed-forward for the next period. error_col < 0: the error is the
    mesh-force estimate (control.mesh_force_estimator, est_c and est_s) from the row's
    columns est_in (the virtual signal's inputs: y_g'', y_p'')."""
    taken = 0
    for k in range(rows.shape[0]):
        command = pid_s[S_OUTPUT] + hold[0]
        taken += kn.sample_period(y, daq, steps, h, command, load[k], p, kx, kc, kz, work,
                                  rows[k], mc, ms)
        if sensors_on:
            measure_rows(sen_c, sen_s, noise[k : k + 1], rows[k : k + 1])
        row = rows[k]
        pid_c[C_SETPOINT] = setpoint[k]
        pid_c[C_FF] = feedforward[k]
        steady[k] = pid_update(pid_c, pid_s, row[kn.O_VEL])
        if first_tick + k + 1 >= enable_at:  # tick index from 1, as its stamp k T
            fx_s[S_ENABLED] = 1.0
        if error_col >= 0:
            error = row[error_col]
        else:
            error = estimate_sample(est_c, est_s, row[est_in[0]], row[est_in[1]])
        y_k = fxlms_update(fx_c, fx_h, tf, tre, tim, mf, mw, fx_w, fx_s, row[kn.O_POS + 1],
                           row[kn.O_VEL + 1], error) + extra[k]
        ripple[k] = y_k
        hold[0] = y_k
        drive[k] = kn.motor_torque_now(mc, ms, steady[k] + y_k)
        applied_weights(fx_c, mf, mw, fx_w, fx_s, weights[k])  # the map's included
    return taken


# Where each error signal is in a sample row (the contract: error_signals.py).
ERROR_COLUMNS = {name: signal.row for name, signal in SIGNALS.items()}


class ClosedLoop:
    """Plant, PID and (optionally) FxLMS stepped together in compiled chunks."""

    def __init__(self, plant: Plant, pid: PidSpeedController,
                 fxlms: FxlmsController | None = None, enable_tick: int = 0,
                 schedule: ProfileSchedule | None = None) -> None:
        self.plant = plant
        self.schedule = schedule if schedule is not None and not schedule.constant else None
        self.pid = pid
        self.fxlms = fxlms or _Inactive()
        self.error_column = ERROR_COLUMNS[fxlms.config.error_signal] if fxlms else 0
        self.enable_tick = enable_tick if fxlms is not None else 2**62
        self.hold = np.zeros(1)
        source = ErrorSource(fxlms.config.error_signal, plant.params) if fxlms else None
        virtual = source is not None and source.signal.virtual
        self.estimator_inputs = np.array(source.signal.inputs if virtual else (0, 0), np.int64)
        self.estimator = (source.estimator if source is not None and source.estimator
                          is not None else MeshForceEstimator(1.0, 1.0, 0.0, 1.0, plant.period))

    def run(self, rows: np.ndarray, steady: np.ndarray, ripple: np.ndarray,
            weights: np.ndarray | None = None, extra: np.ndarray | None = None,
            drive: np.ndarray | None = None) -> None:
        """Advance len(rows) ticks, filling rows, steady, ripple (and weights, drive) in
        place."""
        n = len(rows)
        drive = np.zeros(n) if drive is None else drive
        extra = np.zeros(n) if extra is None else np.ascontiguousarray(extra, dtype=float)
        if weights is None:
            weights = np.zeros((n, len(self.fxlms.weights)))
        f, pl = self.fxlms, self.plant
        sensors = pl.sensors
        # The noise the plant's own stepping would draw for these ticks, in the same order.
        on = not sensors.params.ideal
        noise = sensors.noise(n) if on else np.zeros((0, N_NOISE))
        load = np.full(n, pl.load_torque)
        setpoint = np.full(n, self.pid.coefficients[C_SETPOINT])
        feedforward = np.full(n, self.pid.coefficients[C_FF])
        if self.schedule is not None:  # each period's start, each tick's instant
            ticks = pl.ticks + np.arange(n, dtype=float)
            load = self.schedule.load_torque(ticks * pl.period)
            setpoint = self.schedule.gear_speed((ticks + 1.0) * pl.period)
            ahead = self.schedule.feedforward((ticks + 1.0) * pl.period)  # the next period's
            feedforward = feedforward if ahead is None else ahead
        pl.substeps_taken += run_loop(
            pl.state, pl.daq, pl.steps, pl.h, pl.p, pl.kx, pl.kc,
            pl.kz, pl.work, self.pid.coefficients, self.pid.state, f.coefficients,
            f.harmonics, f.table_f, f.table_re, f.table_im, f.map_f, f.map_w, f.weights,
            f.status,
            self.error_column, self.enable_tick, pl.ticks, self.hold, extra, rows, steady,
            ripple, weights, on, sensors.coefficients, sensors.state, noise, pl.motor_c,
            pl.motor_s, drive, load, setpoint, feedforward, self.estimator.coefficients,
            self.estimator.state, self.estimator_inputs,
        )
        pl.ticks += n
        if n:
            pl.load_torque = float(load[-1])
            self.pid.set_setpoint(float(setpoint[-1]))
            self.pid.set_feedforward(float(feedforward[-1]))
        pl.check_finite()


class _Inactive:
    """The arrays of an FxLMS that never switches on (the loop's signature needs them)."""

    def __init__(self) -> None:
        self.coefficients = np.zeros(N_COEF)
        self.harmonics = np.zeros(0, dtype=np.int64)
        self.table_f = np.array([0.0, 1.0])
        self.table_re = np.zeros(2)
        self.table_im = np.zeros(2)
        self.weights = np.zeros(0)
        self.map_f, self.map_w = np.zeros(0), np.zeros((0, 0))
        self.status = np.zeros(N_STATUS)
