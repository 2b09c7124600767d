"""The traction motor's inverter between a torque command and the torque the rig feels (no ROS).

The paper's motor is ideal: M_d is the command. A drive forms it through its
inverter, at every physics step of the plant (physics.kernel), in this order:

1. the reference: the command rounded to the reference's resolution
   `torque_resolution` (the units of the torque reference a drive takes, e.g. CiA 402's
   0x6071 in per mille of the rated torque) and clipped to +-`torque_limit`;
2. the computation and PWM delay `inverter_delay`: a digital current controller acts on
   a sample one period old and the PWM holds its voltage for a period, 1.5 switching
   periods in all (Bae & Sul 2003, IEEE Trans. Ind. Appl. 39(3)); rounded to whole
   physics steps;
3. the current loop: a PI current controller tuned to cancel the machine's electrical
   pole gives a first-order closed loop of bandwidth `current_loop_bandwidth`
   (Harnefors & Nee 1998, IEEE Trans. Ind. Appl. 34(1)); the torque follows the
   current. Integrated exactly per physics step: over a step the rig gets the lag's
   mean, r + (tau0 - r)(1 - e^(-w h))/(w h), and the lag ends at r + (tau0 - r)e^(-w h).

Each stage is off at 0 (the default): the paper's ideal motor. The inverter starts
as if its first command had held for ever (no start-up transient).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.core.options import check, spec

# Coefficients of kernel.motor_torque.
M_ON, M_DECAY, M_MEAN, M_DELAY, M_LIMIT, M_QUANTUM = range(6)
N_COEF = 6
# State: started flag, the lag's output, the delay line's write index, then the line.
S_STARTED, S_LAG, S_INDEX, S_LINE = range(4)
MAX_DELAY = 0.01  # [s]


@dataclass(frozen=True)
class InverterParameters:
    """The drive's inverter (plant_node parameters, `gear-whine simulate --config`)."""

    current_loop_bandwidth: float = spec(
        0.0, "Hz", "bandwidth of the closed current loop, first order (0: ideal)",
        "traction inverters switching at 10 kHz: 1-2 kHz (Harnefors & Nee 1998: an "
        "IMC-tuned PI loop is first order)", low=0.0, high=1e5)
    inverter_delay: float = spec(
        0.0, "s", "computation and PWM delay from command to voltage, rounded to whole "
        "physics steps (0: none)", "1.5 switching periods (Bae & Sul 2003): 150 us at "
        "10 kHz (13 steps of 11.1 us: 144 us)",
        low=0.0, high=MAX_DELAY)
    torque_limit: float = spec(
        0.0, "N m", "largest magnitude of M_d (0: unlimited)", "the motor's peak torque", low=0.0,
        high=1e5)
    torque_resolution: float = spec(
        0.0, "N m", "step of the torque reference (0: continuous)", "a 16-bit reference "
        "over +-327 N m: 0.01 N m; CiA 402 0x6071: 1 per mille of the rated torque",
        low=0.0, high=100.0)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))

    @property
    def ideal(self) -> bool:
        """M_d is the command at every step."""
        return not (self.current_loop_bandwidth or self.inverter_delay or self.torque_limit
                    or self.torque_resolution)

    def delay_steps(self, step: float) -> int:
        """The delay in whole physics steps of length `step` [s]."""
        return round(self.inverter_delay / step)

    def coefficients(self, step: float) -> np.ndarray:
        """The coefficient vector of kernel.motor_torque for physics steps of `step` [s]."""
        c = np.zeros(N_COEF)
        c[M_ON] = 0.0 if self.ideal else 1.0
        if self.current_loop_bandwidth > 0.0:
            wh = 2.0 * math.pi * self.current_loop_bandwidth * step
            c[M_DECAY] = math.exp(-wh)
            c[M_MEAN] = -math.expm1(-wh) / wh
        c[M_DELAY] = self.delay_steps(step)
        c[M_LIMIT] = self.torque_limit
        c[M_QUANTUM] = self.torque_resolution
        return c

    def state(self, step: float) -> np.ndarray:
        """A fresh state vector (not started) for physics steps of `step` [s]."""
        return np.zeros(S_LINE + self.delay_steps(step) + 1)
