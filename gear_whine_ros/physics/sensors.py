"""What a rig's sensors make of the sampled signals: noise, resolution, range (no ROS).

The kernel samples the ideal signals (physics.kernel.sample_period: angles at the
sample instant, velocities and accelerations derived the way a DAQ derives them).
`SensorModel.measure(rows)` turns those rows into what an instrumented rig would
record, in place, every non-ideality off by default (the paper's ideal case):

* encoders (the four angles): quantised to `encoder_counts` per revolution, with a sin/cos
  encoder's interpolation error (amplitude `encoder_interpolation_error`, periodic in
  the line period 2 pi / `encoder_lines`) added before quantising. The velocities are
  then the increments of the quantised angle over a period, Delta theta_q / T, and, with
  `angular_acceleration_source: encoder`, the angular accelerations their second
  differences (Delta_k - Delta_(k-1)) / T^2: exactly the kernel's DAQ formulas applied
  to the counts, so quantisation noise is differentiated twice (a count step q gives
  q / T^2 of angular acceleration);
* accelerometers (the bearings' x and y, and the angular accelerations with
  `angular_acceleration_source: accelerometer`): a sensitivity error, white noise of
  the given density over the DAQ's band (standard deviation density x sqrt(fs / 2)),
  then an ADC of `adc_bits` over +-range: quantised to range / 2^(bits - 1), clipped.

The noise comes from a numpy Generator seeded with `noise_seed`, drawn in tick order,
so the same seed gives the same samples however the ticks are grouped into calls (one
row at a time, blocks, or the compiled closed loop).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.jit import kernel_jit
from gear_whine_ros.core.options import check, spec
from gear_whine_ros.physics import kernel as kn

SOURCES = ("encoder", "accelerometer")
N_NOISE = 8  # normal variates per tick: 4 accelerometers, 4 angular accelerometers
# Coefficients of measure_rows.
(C_COUNTS, C_LINES, C_INTERP, C_ACC_SIGMA, C_ACC_GAIN, C_ALPHA_SIGMA, C_ALPHA_GAIN,
 C_ACC_RANGE, C_ACC_BITS, C_ALPHA_RANGE, C_ALPHA_BITS, C_ALPHA_FROM_ENCODER, C_PERIOD) = (
    range(13))
N_COEF = 13
# State: the last quantised angle and its increment per encoder channel.
S_ANGLE, S_INCREMENT, S_STARTED = 0, 4, 8
N_STATE = 9


@dataclass(frozen=True)
class SensorParameters:
    """The rig's sensors (plant_node parameters, `gear-whine simulate --config`)."""

    encoder_counts: int = spec(0, "counts/rev", "encoder resolution after interpolation "
                                "(0: ideal angle)", "e.g. a 2048-line sin/cos encoder "
                                "interpolated 4096-fold: 2^23 (Heidenhain ERN 1387 class)",
                                low=0, high=2**32)
    encoder_lines: int = spec(0, "lines/rev", "signal periods of a sin/cos encoder per "
                               "revolution (0: no interpolation error)", "Heidenhain ERN "
                               "1387: 2048", low=0, high=2**20)
    encoder_interpolation_error: float = spec(
        0.0, "rad", "amplitude of the interpolation error, periodic in the line period",
        "sin/cos encoders: about 1 % of a signal period (Heidenhain, 'Interpolation "
        "error' in the encoder catalogues)", low=0.0, high=0.01)
    angular_acceleration_source: str = spec(
        "encoder", "-", "where the angular accelerations come from: the encoder's counts "
        "differentiated twice, or angular accelerometers", "chosen", choices=SOURCES)
    accelerometer_noise_density: float = spec(
        0.0, "m/s^2/sqrt(Hz)", "white noise of the bearing accelerometers",
        "IEPE accelerometers, 100 mV/g class: 2e-4 to 1e-3 (20-100 ug/sqrt(Hz))",
        low=0.0, high=1.0)
    accelerometer_sensitivity_error: float = spec(
        0.0, "-", "relative gain error of the bearing accelerometers",
        "IEPE calibration tolerance +-5 %", low=-0.2, high=0.2)
    accelerometer_range: float = spec(
        0.0, "m/s^2", "full scale of the accelerometer channel's ADC (0: unlimited)",
        "IEPE 100 mV/g into a +-10 V input: 981 m/s^2", low=0.0, high=1e6)
    angular_accelerometer_noise_density: float = spec(
        0.0, "rad/s^2/sqrt(Hz)", "white noise of the angular accelerometers",
        "chosen: a pair of IEPE accelerometers 0.1 m apart, 2e-4 m/s^2/sqrt(Hz) each, "
        "gives about 3e-3", low=0.0, high=100.0)
    angular_accelerometer_sensitivity_error: float = spec(
        0.0, "-", "relative gain error of the angular accelerometers", "as the "
        "accelerometers'", low=-0.2, high=0.2)
    angular_accelerometer_range: float = spec(
        0.0, "rad/s^2", "full scale of the angular accelerometers' ADC (0: unlimited)",
        "chosen", low=0.0, high=1e8)
    adc_bits: int = spec(0, "bits", "resolution of every accelerometer channel's ADC over "
                          "+-range (0: ideal)", "DAQ cards for vibration: 24 bits",
                          low=0, high=32)
    noise_seed: int = spec(0, "-", "seed of the sensor noise (the same seed, the same "
                            "samples)", "chosen", low=0, high=2**31 - 1)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))
        for name in ("encoder_counts", "encoder_lines", "adc_bits", "noise_seed"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ParameterError(f"parameter '{name}' = {value!r} must be an integer")
        if self.adc_bits and not (self.accelerometer_range and (
                self.angular_acceleration_source == "encoder"
                or self.angular_accelerometer_range)):
            raise ParameterError("parameter 'adc_bits' needs the accelerometer ranges "
                                 "(accelerometer_range, and angular_accelerometer_range "
                                 "with angular accelerometers) over which it quantises")

    @property
    def ideal(self) -> bool:
        """Every sensor ideal: measure() changes nothing."""
        return (self.encoder_counts == 0 and self.encoder_interpolation_error == 0.0
                and self.angular_acceleration_source == "encoder"
                and self.accelerometer_noise_density == 0.0
                and self.accelerometer_sensitivity_error == 0.0
                and self.accelerometer_range == 0.0 and self.adc_bits == 0)

    def coefficients(self, period: float) -> np.ndarray:
        """The coefficient vector of measure_rows for a sample period [s]."""
        band = math.sqrt(0.5 / period)  # sqrt of the DAQ's band, fs / 2
        c = np.zeros(N_COEF)
        c[C_COUNTS] = self.encoder_counts
        c[C_LINES] = self.encoder_lines
        c[C_INTERP] = self.encoder_interpolation_error if self.encoder_lines else 0.0
        c[C_ACC_SIGMA] = self.accelerometer_noise_density * band
        c[C_ACC_GAIN] = 1.0 + self.accelerometer_sensitivity_error
        c[C_ALPHA_SIGMA] = self.angular_accelerometer_noise_density * band
        c[C_ALPHA_GAIN] = 1.0 + self.angular_accelerometer_sensitivity_error
        c[C_ACC_RANGE] = self.accelerometer_range
        c[C_ALPHA_RANGE] = self.angular_accelerometer_range
        c[C_ACC_BITS] = c[C_ALPHA_BITS] = self.adc_bits
        c[C_ALPHA_FROM_ENCODER] = 1.0 if self.angular_acceleration_source == "encoder" else 0.0
        c[C_PERIOD] = period
        return c


@kernel_jit
def _adc(x: float, full_scale: float, bits: float) -> float:
    """An ADC over +-full_scale (0: none) of `bits` (0: no quantisation)."""
    if full_scale <= 0.0:
        return x
    if bits > 0.0:
        q = full_scale / 2.0 ** (bits - 1.0)
        x = math.floor(x / q + 0.5) * q
    return min(max(x, -full_scale), full_scale)


@kernel_jit
def measure_rows(c: np.ndarray, state: np.ndarray, noise: np.ndarray,
                 rows: np.ndarray) -> None:
    """The sensors' view of sampled rows (kernel layout), in place; noise: (n, N_NOISE)
    standard normal variates, one row per tick (see the module docstring)."""
    period = c[C_PERIOD]
    counts = c[C_COUNTS]
    for k in range(rows.shape[0]):
        row = rows[k]
        if counts > 0.0 or c[C_INTERP] > 0.0:
            for j in range(4):
                theta = row[kn.O_POS + j]
                if c[C_INTERP] > 0.0:
                    theta += c[C_INTERP] * math.sin(c[C_LINES] * theta)
                if counts > 0.0:
                    q = 2.0 * math.pi / counts
                    theta = math.floor(theta / q) * q
                if state[S_STARTED] < 0.5:  # as if turning at the sampled speed before
                    state[S_INCREMENT + j] = row[kn.O_VEL + j] * period
                    state[S_ANGLE + j] = theta - state[S_INCREMENT + j]
                inc = theta - state[S_ANGLE + j]
                row[kn.O_POS + j] = theta
                row[kn.O_VEL + j] = inc / period
                if c[C_ALPHA_FROM_ENCODER] > 0.5:
                    row[kn.O_ALPHA + j] = (inc - state[S_INCREMENT + j]) / (period * period)
                state[S_ANGLE + j] = theta
                state[S_INCREMENT + j] = inc
            state[S_STARTED] = 1.0
        for j in range(4):
            a = row[kn.O_ACC + j] * c[C_ACC_GAIN] + c[C_ACC_SIGMA] * noise[k, j]
            row[kn.O_ACC + j] = _adc(a, c[C_ACC_RANGE], c[C_ACC_BITS])
        if c[C_ALPHA_FROM_ENCODER] < 0.5:
            for j in range(4):
                a = row[kn.O_ALPHA + j] * c[C_ALPHA_GAIN] + c[C_ALPHA_SIGMA] * noise[k, 4 + j]
                row[kn.O_ALPHA + j] = _adc(a, c[C_ALPHA_RANGE], c[C_ALPHA_BITS])


class SensorModel:
    """The rig's sensors over a run: measure() the rows in tick order."""

    def __init__(self, params: SensorParameters, period: float) -> None:
        self.params = params
        self.coefficients = params.coefficients(period)
        self.rng = np.random.default_rng(params.noise_seed)
        self.state = np.zeros(N_STATE)

    def noise(self, n: int) -> np.ndarray:
        """The next n ticks' standard normal variates (the generator's order: ticks)."""
        return self.rng.standard_normal((n, N_NOISE))

    def measure(self, rows: np.ndarray) -> np.ndarray:
        """The rows (n, N_OUT), as the sensors give them, in place; returned."""
        if not self.params.ideal:
            measure_rows(self.coefficients, self.state, self.noise(len(rows)), rows)
        return rows
