"""The plant API (no ROS): advance the 8-DOF rig by one sensor period, read its sensors.

    plant = Plant(RigParameters())
    sample = plant.step(drive_torque)      # M_d = T_s + y, ideal motor (eq. 21)
    sample.velocity[1], sample.mesh["normal_force"]

By default the motor is ideal: the drive torque is the command, held constant over the
sensor period (zero-order hold, as a torque command to a drive would be). With
InverterParameters the command reaches the rig through the inverter's reference,
delay and current loop at every physics step (physics.inverter); the sensors likewise
(physics.sensors).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.core.errors import ParameterError, SimulationError
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.friction import (
    hertz_pressure,
    lubricant_constants,
    reduced_modulus,
)
from gear_whine_ros.physics.geometry import GearGeometry, gear_geometry
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.linear_model import max_stable_step
from gear_whine_ros.physics.mesh_stiffness import (
    MeshStiffness,
    mesh_damping_ratio_to_coefficient,
    mesh_stiffness,
)
from gear_whine_ros.physics.motor import HarmonicRipple, HeldRipple, MotorCommand, carried_weights
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorModel, SensorParameters

# Row layout of the sampled output (see kernel.sample_period).
POSITION = slice(kn.O_POS, kn.O_POS + 4)
VELOCITY = slice(kn.O_VEL, kn.O_VEL + 4)
ANGULAR_ACCELERATION = slice(kn.O_ALPHA, kn.O_ALPHA + 4)
BEARING_ACCELERATION = slice(kn.O_ACC, kn.O_ACC + 4)  # x_g, y_g, x_p, y_p
MESH = slice(kn.O_MESH, kn.N_OUT)
assert MESH.stop - MESH.start == len(MESH_FIELDS)

_NONE = np.zeros(0)
_NO_ORDERS = np.zeros(0, dtype=np.int64)
_NO_STEPS = np.zeros(0, dtype=np.int64)

# Range of the friction fit this project treats as valid at the operating point.
HERTZ_PRESSURE_RANGE = (0.1e9, 3.0e9)  # [Pa]
ENTRAINING_VELOCITY_RANGE = (0.1, 30.0)  # [m/s]


@dataclass(frozen=True)
class Sample:
    """One sensor tick. Arrays are in JOINT_NAMES order (drive, gear, pinion, load)."""

    time: float  # [s] simulation time of the sample instant
    position: np.ndarray  # [rad]
    velocity: np.ndarray  # [rad/s], period mean
    angular_acceleration: np.ndarray  # [rad/s^2], sinc^2 anti-aliased
    gear_bearing_accel: np.ndarray  # [m/s^2] (x = PLOA, y = LOA) of the drive-shaft bearing
    pinion_bearing_accel: np.ndarray  # [m/s^2] of the driven-shaft bearing
    mesh: dict[str, float]  # ground truth, MESH_FIELDS

    @classmethod
    def from_row(cls, time: float, row: np.ndarray) -> Sample:
        acc = row[BEARING_ACCELERATION]
        return cls(
            time=time,
            position=row[POSITION].copy(),
            velocity=row[VELOCITY].copy(),
            angular_acceleration=row[ANGULAR_ACCELERATION].copy(),
            gear_bearing_accel=acc[0:2].copy(),
            pinion_bearing_accel=acc[2:4].copy(),
            mesh=dict(zip(MESH_FIELDS, row[MESH].tolist(), strict=True)),
        )


class Plant:
    """The 8-DOF spur gear rig, integrated by the compiled kernel.

    Parameters
    ----------
    params : RigParameters
        Validated parameters (SI).
    stiffness : MeshStiffness, optional
        Overrides the table the parameters ask for (tests, user tables).
    sensors : SensorParameters, optional
        What the sampled rows go through (physics.sensors); ideal by default.
    inverter : InverterParameters, optional
        What the drive torque command goes through (physics.inverter); ideal by default.
    """

    def __init__(self, params: RigParameters, stiffness: MeshStiffness | None = None,
                 sensors: SensorParameters | None = None,
                 inverter: InverterParameters | None = None) -> None:
        self.params = params
        self.at_start = params.at_start  # the operating point at t = 0 of the profiles
        self.load_torque = self.at_start.load_torque  # [N m] M_L over the next call
        self.sensor_params = sensors or SensorParameters()
        self.inverter_params = inverter or InverterParameters()
        self.geometry: GearGeometry = gear_geometry(params)
        if stiffness is None:
            stiffness = mesh_stiffness(params, self.geometry)
        self.stiffness = stiffness
        self.steps = params.substeps
        self.h = params.step
        self.period = params.sensor_period
        self.p = pack_parameters(params, self.geometry, self.stiffness)
        self._check_step()
        self.kx = np.ascontiguousarray(self.stiffness.breakpoints, dtype=np.float64)
        self.kc = np.ascontiguousarray(self.stiffness.coefficients, dtype=np.float64)
        self.kz = np.ascontiguousarray(self.stiffness.zone_segments, dtype=np.int64)
        self.work = np.zeros((7, kn.N_STATE))
        self.state = np.zeros(kn.N_STATE)
        self.daq = np.zeros(kn.N_DAQ)
        self.row = np.zeros(kn.N_OUT)
        self._block_rows = np.zeros((0, kn.N_OUT))
        self._block_applied = np.zeros((0, 3))
        self._held = 0.0  # [N m] the held ripple sample in force (HeldRipple)
        self._in_force: HarmonicRipple | None = None  # the coefficients a ramp starts from
        self._ramp_steps = 1  # physics steps of the last block: its ramp's length
        self.ticks = 0
        self.substeps_taken = 0
        self._check_friction_range()
        self.reset()

    # -- initial conditions -------------------------------------------------------------
    @property
    def target_gear_speed(self) -> float:
        """Gear speed [rad/s] at the target mesh frequency: 2 pi f_mesh / z_g."""
        return 2.0 * math.pi * self.at_start.mesh_frequency / self.params.teeth_gear

    @property
    def static_drive_torque(self) -> float:
        """Drive torque [N m] that balances M_L without friction: M_L r_bg / r_bp."""
        g = self.geometry
        return self.at_start.load_torque * g.base_radius_gear / g.base_radius_pinion

    def reset(self, start: str | None = None) -> None:
        """Set the initial state: 'rest' or 'feedforward' (default: the parameter `start`)."""
        start = start or self.params.start
        y = np.zeros(kn.N_STATE)
        if start == "feedforward":
            self.set_steady_state(y)
        self.state[:] = y
        # DAQ memory as if the state had held before t = 0.
        self.daq[:] = 0.0
        channels = np.zeros(kn.N_STATE)
        kn._channels(y, self.p, channels)
        self.daq[kn.DAQ_VALUE : kn.DAQ_VALUE + 8] = channels[:8]
        self.daq[kn.DAQ_INCREMENT : kn.DAQ_INCREMENT + 8] = y[8:16] * self.period  # rates
        diag = np.zeros(kn.N_STATE)
        kn.diagnostics(y, self.p, self.kx, self.kc, self.kz, diag)
        t = self.period
        for j, value in enumerate((diag[kn.D_FN], diag[kn.D_DELTA])):  # constant before t = 0
            self.daq[kn.DAQ_INTEGRALS + 2 * j] = value * t * t / 2.0
            self.daq[kn.DAQ_INTEGRALS + 2 * j + 1] = value * t
        self.ticks = 0
        self._held = 0.0
        self._in_force = None
        self._ramp_steps = 1
        self.load_torque = self.at_start.load_torque
        self.sensors = SensorModel(self.sensor_params, self.period)  # its noise from the seed
        self.motor_c = self.inverter_params.coefficients(self.h)
        self.motor_s = self.inverter_params.state(self.h)

    def set_steady_state(self, y: np.ndarray) -> None:
        """Static equilibrium under M_L at the target speed (friction and damping aside)."""
        p, g = self.at_start, self.geometry
        w_g = self.target_gear_speed
        w_p = w_g * g.base_radius_gear / g.base_radius_pinion
        f_n = p.load_torque / g.base_radius_pinion
        y_g = -f_n / p.bearing_stiffness_y
        y_p = f_n / p.bearing_stiffness_y
        delta = f_n / self.stiffness.mean
        y[1] = g.base_radius_gear * f_n / p.shaft_stiffness  # drive shaft twist
        y[2] = delta - y_g + y_p  # e = delta - y_g + y_p
        y[3] = -p.load_torque / p.shaft_stiffness  # load shaft twist u_L
        y[5], y[7] = y_g, y_p
        y[8], y[9], y[10], y[11] = w_g, w_g, w_p, w_p

    # -- stepping -------------------------------------------------------------------------
    def set_load_torque(self, value: float) -> None:
        """M_L [N m] from the next call on (a load profile's value)."""
        if not math.isfinite(value):
            raise ValueError(f"load torque must be finite, got {value!r}")
        self.load_torque = float(value)

    @property
    def time(self) -> float:
        return self.ticks * self.period

    def step_row(self, drive_torque: float, out: np.ndarray | None = None) -> np.ndarray:
        """Advance one sensor period under the command M_d [N m]; the raw output row
        (fast path)."""
        if not math.isfinite(drive_torque):
            raise ValueError(f"drive torque must be finite, got {drive_torque!r}")
        row = self.row if out is None else out
        self.substeps_taken += kn.sample_period(
            self.state, self.daq, self.steps, self.h, drive_torque, self.load_torque,
            self.p, self.kx, self.kc, self.kz, self.work, row, self.motor_c, self.motor_s,
        )
        self.ticks += 1
        if not math.isfinite(row[kn.O_MESH + kn.D_FN]):  # a NaN anywhere reaches F_N at once
            self.check_finite()
        self.sensors.measure(row[None, :])
        return row

    def step_block(self, n: int, command: MotorCommand, extra: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Advance n sensor periods with the motor forming M_d at every physics step.

        Returns views of the sampled rows (n, N_OUT) and of what was commanded and
        applied from each period's start (n, 3: T_s, ripple, M_d), valid until the next
        call. `extra`
        [N m]: a torque added at every physics step (n * substeps values).
        """
        if n < 1:
            raise ValueError(f"a block needs at least one period, got {n}")
        if len(self._block_rows) < n:
            self._block_rows = np.zeros((n, kn.N_OUT))
            self._block_applied = np.zeros((n, 3))
        rows, applied = self._block_rows[:n], self._block_applied[:n]
        extra = _NONE if extra is None else np.ascontiguousarray(extra, dtype=np.float64)
        if len(extra) not in (0, n * self.steps) or not np.all(np.isfinite(extra)):
            raise ValueError(f"extra torque: need {n * self.steps} finite values")
        mode, orders, w, joint, teeth, gain, limit, at, held, before = self._ripple(
            command.ripple)
        self.substeps_taken += kn.run_block(
            self.state, self.daq, self.steps, self.h, self.load_torque, self.p,
            self.kx, self.kc, self.kz, self.work, command.steady, command.fade0,
            command.fade_step, mode, orders, w, self._ramp_start(command.ripple), joint,
            teeth, gain, limit, at, held, before, extra, rows, applied, self.motor_c,
            self.motor_s)
        # At the block's end the new set is in force: the next ramp starts from it.
        self._in_force = command.ripple if isinstance(command.ripple, HarmonicRipple) else None
        self._ramp_steps = n * self.steps
        if isinstance(command.ripple, HeldRipple):
            taken = np.flatnonzero(at < n * self.steps)
            if len(taken):
                self._held = float(held[taken[-1]])
        self.ticks += n
        self.check_finite()
        self.sensors.measure(rows)
        return rows, applied

    def drive_torque_now(self, command: float) -> float:
        """M_d [N m] the rig gets over the next physics step for a torque command."""
        return float(kn.motor_torque_now(self.motor_c, self.motor_s, command))

    def applied_now(self, command: MotorCommand) -> tuple[float, float, float]:
        """(T_s, ripple, M_d) the command gives from now on (the first physics step)."""
        u = 0.0
        ripple = command.ripple
        if isinstance(ripple, HarmonicRipple):  # the first step of a ramp as long as the last
            u = kn.harmonic_ripple(self.state, self.daq, self.p, ripple.orders, ripple.weights,
                                   self._ramp_start(ripple), 1.0 / self._ramp_steps,
                                   ripple.joint, ripple.teeth, ripple.gain, ripple.limit)
        elif isinstance(ripple, HeldRipple):
            started = np.flatnonzero(self._held_steps(ripple) <= 0)
            u = float(ripple.torque[started[-1]]) if len(started) else self._held
        u *= min(max(command.fade0, 0.0), 1.0)
        return command.steady, u, self.drive_torque_now(command.steady + u)

    def _ramp_start(self, ripple: HarmonicRipple | HeldRipple | None) -> np.ndarray:
        """The coefficients a new harmonic set ramps from: the set in force, where it has
        the same orders and phase reference; else none (zeros: the ripple rises from 0)."""
        if not isinstance(ripple, HarmonicRipple):
            return _NONE
        was = self._in_force
        carried = None if was is None else carried_weights(was, was.weights, ripple)
        if carried is None:
            return np.zeros(len(ripple.weights))
        return np.ascontiguousarray(carried, dtype=np.float64)

    def _ripple(self, ripple: HarmonicRipple | HeldRipple | None) -> tuple:
        """run_block's ripple arguments for a command."""
        if isinstance(ripple, HarmonicRipple):
            return (kn.RIPPLE_HARMONIC, np.ascontiguousarray(ripple.orders, dtype=np.int64),
                    np.ascontiguousarray(ripple.weights, dtype=np.float64), ripple.joint,
                    ripple.teeth, ripple.gain, ripple.limit, _NO_STEPS, _NONE, 0.0)
        if isinstance(ripple, HeldRipple):
            return (kn.RIPPLE_HELD, _NO_ORDERS, _NONE, 0, 0.0, 0.0, 0.0,
                    np.maximum(self._held_steps(ripple), 0),
                    np.ascontiguousarray(ripple.torque, dtype=np.float64), self._held)
        return kn.RIPPLE_NONE, _NO_ORDERS, _NONE, 0, 0.0, 0.0, 0.0, _NO_STEPS, _NONE, 0.0

    def _held_steps(self, ripple: HeldRipple) -> np.ndarray:
        """Physics steps from now to each sample: a drive takes a sample up at the first
        step at or after its time (a millionth of a step of rounding allowed)."""
        steps = np.ceil((np.asarray(ripple.time, dtype=float) - self.time) / self.h - 1e-6)
        return steps.astype(np.int64)

    def step(self, drive_torque: float) -> Sample:
        """Advance one sensor period under M_d [N m] and return the sampled sensors."""
        row = self.step_row(drive_torque)
        return Sample.from_row(self.time, row)

    def run(self, drive_torque: np.ndarray) -> np.ndarray:
        """Advance len(drive_torque) periods open loop under these commands; rows
        (N, N_OUT) (bench, tests)."""
        m_d = np.ascontiguousarray(drive_torque, dtype=np.float64)
        if not np.all(np.isfinite(m_d)):
            raise ValueError("drive torque must be finite")
        out = np.zeros((len(m_d), kn.N_OUT))
        self.substeps_taken += kn.run_open_loop(
            self.state, self.daq, self.steps, self.h, m_d, self.load_torque, self.p,
            self.kx, self.kc, self.kz, self.work, out, self.motor_c, self.motor_s,
        )
        self.ticks += len(m_d)
        self.check_finite()
        return out

    def check_finite(self) -> None:
        """Raise a clear error if the state is no longer finite (diverged integration)."""
        if not np.all(np.isfinite(self.state)):
            raise SimulationError(
                f"the integration diverged by t = {self.time:.6f} s (time_step {self.h:g} s): "
                "the drive torque or the parameters drive the rig out of any physical range"
            )

    def energy(self) -> float:
        """Mechanical energy [J] stored in the rig (kinetic + elastic), for checks."""
        p, y = self.params, self.state
        zone = self._zone()
        k_m = kn.mesh_stiffness_at(kn._unwrapped_phi(y[0], zone, self.p), zone, self.p,
                                   self.kx, self.kc, self.kz)
        delta = y[2] + y[5] - y[7]
        kinetic = 0.5 * (
            p.inertia_drive * y[8] ** 2 + p.inertia_gear * y[9] ** 2
            + p.inertia_pinion * y[10] ** 2 + p.inertia_load * y[11] ** 2
            + p.mass_gear * (y[12] ** 2 + y[13] ** 2) + p.mass_pinion * (y[14] ** 2 + y[15] ** 2)
        )
        elastic = 0.5 * (
            p.shaft_stiffness * (y[1] ** 2 + y[3] ** 2) + k_m * delta**2
            + p.bearing_stiffness_x * (y[4] ** 2 + y[6] ** 2)
            + p.bearing_stiffness_y * (y[5] ** 2 + y[7] ** 2)
        )
        return kinetic + elastic

    def _zone(self) -> int:
        phi = self.state[0] % self.geometry.mesh_angle
        return int(self.geometry.zone_of(self.geometry.base_radius_gear * phi))

    def _check_step(self) -> None:
        """Refuse a step RK4 cannot integrate stably at the stiffest point of the mesh."""
        k_max = float(np.max(self.stiffness.table(2048)[1]))
        limit = max_stable_step(self.params, k_max, self.p[kn.CM_RATIO])
        if self.h > limit:
            raise ParameterError(
                f"parameter 'time_step' = {self.params.time_step:g} s is outside the allowed "
                f"range (0, {limit:.3g}] s: RK4 is unstable above it for these parameters "
                "(the mesh mode is the fastest)"
            )

    def _check_friction_range(self) -> None:
        """Warn when the operating point lies outside the range the friction fit is used in."""
        if self.params.friction == "none":
            return
        g, p = self.geometry, self.at_start
        rho_g, rho_p = g.ac, g.ae - g.ac
        radius = rho_g * rho_p / g.ae
        e_star = reduced_modulus(p.youngs_modulus, p.poisson_ratio)
        ph = hertz_pressure(abs(p.load_torque) / g.base_radius_pinion, radius, p.face_width,
                            e_star)
        ve = self.target_gear_speed * rho_g
        lo, hi = HERTZ_PRESSURE_RANGE
        vlo, vhi = ENTRAINING_VELOCITY_RANGE
        if not (lo <= ph <= hi and vlo <= ve <= vhi):
            warnings.warn(
                f"friction fit (Xu 2007) used outside its range at the operating point: "
                f"Ph = {ph / 1e9:.2f} GPa (range {lo / 1e9:g}-{hi / 1e9:g}), "
                f"Ve = {ve:.2f} m/s (range {vlo:g}-{vhi:g})",
                stacklevel=3,
            )


def pack_parameters(p: RigParameters, g: GearGeometry, k: MeshStiffness) -> np.ndarray:
    """The flat float64 parameter vector the kernel reads (layout in kernel.py)."""
    v = np.zeros(kn.N_PARAMS)
    v[kn.J_D], v[kn.J_G], v[kn.J_P], v[kn.J_L] = (
        p.inertia_drive, p.inertia_gear, p.inertia_pinion, p.inertia_load,
    )
    v[kn.M_G], v[kn.M_P] = p.mass_gear, p.mass_pinion
    v[kn.K_S], v[kn.C_S] = p.shaft_stiffness, p.shaft_damping
    v[kn.K_BX], v[kn.K_BY] = p.bearing_stiffness_x, p.bearing_stiffness_y
    v[kn.C_BX], v[kn.C_BY] = p.bearing_damping_x, p.bearing_damping_y
    v[kn.R_BG], v[kn.R_BP], v[kn.SIGMA] = g.base_radius_gear, g.base_radius_pinion, g.base_pitch
    v[kn.AB], v[kn.AE], v[kn.EPS], v[kn.MESH_ANGLE] = g.ab, g.ae, g.contact_ratio, g.mesh_angle
    v[kn.CM_RATIO] = mesh_damping_ratio_to_coefficient(p, g, k.mean)
    v[kn.FRICTION_ON] = 1.0 if p.friction == "xu" else 0.0
    v[kn.FACE_WIDTH] = p.face_width
    v[kn.E_STAR] = reduced_modulus(p.youngs_modulus, p.poisson_ratio)
    v[kn.LOG10_NU], v[kn.MU_BASE] = lubricant_constants(p.lubricant_viscosity,
                                                        p.surface_roughness)
    v[kn.PERIODIC] = 1.0 if k.periodic else 0.0
    v[kn.INV_J_D], v[kn.INV_J_G] = 1.0 / p.inertia_drive, 1.0 / p.inertia_gear
    v[kn.INV_J_P], v[kn.INV_J_L] = 1.0 / p.inertia_pinion, 1.0 / p.inertia_load
    v[kn.INV_M_G], v[kn.INV_M_P] = 1.0 / p.mass_gear, 1.0 / p.mass_pinion
    for zone in (0, 1):
        v[kn.INV_H_ZONE0 + zone] = _uniform_inverse_spacing(k, zone)
    v[kn.PHI_SINGLE] = g.single_start_angle
    v[kn.INV_MESH_ANGLE] = 1.0 / g.mesh_angle
    v[kn.XI_PER_RAD] = g.base_radius_gear / g.base_pitch
    v[kn.PHI_PITCH_EVENT] = g.pitch_event_angle
    return v


def _uniform_inverse_spacing(k: MeshStiffness, zone: int) -> float:
    """1 / knot spacing of the zone's segments if they are uniform, else 0 (search)."""
    lo, hi = k.zone_segments[zone]
    h = np.diff(k.breakpoints[lo : hi + 2])
    if k.periodic or np.ptp(h) > 1e-9 * h.mean():
        return 0.0
    return 1.0 / h.mean()

