"""Parameters of the emulated rig: one validated, typed object with a source for every default.

The paper (Section 2) gives the gear pair (70/48 teeth, module 2 mm, 20 deg) and the
operating point (mesh frequency 200 Hz, M_L = 20 N m, step 1e-6 s). Everything else
is taken from the literature listed in ``docs/model.md`` or is an
assumption stated beside the value. Names are flat so that they map one-to-one onto
ROS parameters of the plant node (``config/rig.yaml``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from gear_whine_ros.core import options
from gear_whine_ros.core.options import NON_NEGATIVE, POSITIVE, check, from_mapping, spec
from gear_whine_ros.physics.profiles import ProfileSchedule, schedule_of

MAX_TEETH = 400  # teeth of a gear, at most


@dataclass(frozen=True)
class RigParameters:
    """Everything the plant needs, in SI units. Construct with :meth:`from_mapping`."""

    # --- gear pair geometry (paper, Section 2.2) -------------------------------------
    teeth_gear: int = spec(70, "-", "teeth of the driving gear (subscript g)", "paper 2.2",
                            low=12, high=MAX_TEETH)
    teeth_pinion: int = spec(48, "-", "teeth of the driven pinion (subscript p)", "paper 2.2",
                              low=12, high=MAX_TEETH)
    module: float = spec(2e-3, "m", "normal module", "paper 2.2", **POSITIVE, high=0.05)
    pressure_angle_deg: float = spec(20.0, "deg", "pressure angle alpha", "paper 2.2",
                                      low=10.0, high=35.0)
    addendum_coefficient: float = spec(1.0, "-", "addendum / module",
                                        "assumed: standard full-depth tooth (ISO 53)",
                                        low=0.5, high=1.5)
    dedendum_coefficient: float = spec(1.25, "-", "dedendum / module",
                                        "assumed: standard full-depth tooth (ISO 53)",
                                        low=0.8, high=1.6)
    face_width: float = spec(0.020, "m", "face width b (both gears)",
                              "assumed (paper gives none), docs/model.md", **POSITIVE, high=0.5)
    bore_diameter_gear: float = spec(0.020, "m", "bore diameter of the gear (fillet foundation)",
                                      "assumed (paper gives none), docs/model.md", **POSITIVE)
    bore_diameter_pinion: float = spec(0.020, "m", "bore diameter of the pinion",
                                        "assumed (paper gives none), docs/model.md", **POSITIVE)
    youngs_modulus: float = spec(206e9, "Pa", "Young's modulus (steel)", "docs/model.md",
                                  low=1e9, high=1e12)
    poisson_ratio: float = spec(0.3, "-", "Poisson's ratio (steel)", "docs/model.md",
                                 low=0.0, high=0.5, low_open=True)

    # --- lumped masses and inertias ----------------------------------------------------
    inertia_drive: float = spec(4.3e-3, "kg m^2", "motor (drive side) inertia J_d",
                                 "Chaari et al., Shock Vib. 19(4) 2012", **POSITIVE)
    inertia_gear: float = spec(5.88e-3, "kg m^2", "gear inertia J_g",
                                "solid steel disc at the pitch radius, b = 20 mm (docs/model.md)",
                                **POSITIVE)
    inertia_pinion: float = spec(1.30e-3, "kg m^2", "pinion inertia J_p",
                                  "solid steel disc at the pitch radius, b = 20 mm (docs/model.md)",
                                  **POSITIVE)
    inertia_load: float = spec(4.5e-3, "kg m^2", "load inertia J_L", "Chaari et al. 2012",
                                **POSITIVE)
    mass_gear: float = spec(2.40, "kg", "gear (and drive-shaft bearing block) mass m_g",
                             "solid steel disc, b = 20 mm (docs/model.md)", **POSITIVE)
    mass_pinion: float = spec(1.13, "kg", "pinion (and driven-shaft bearing block) mass m_p",
                               "solid steel disc, b = 20 mm (docs/model.md)", **POSITIVE)

    # --- shafts and bearings --------------------------------------------------------------
    shaft_stiffness: float = spec(1e5, "N m/rad", "torsional stiffness K_s of both shafts",
                                   "Chaari et al. 2012", **POSITIVE)
    shaft_damping: float = spec(23.1, "N m s/rad", "torsional damping C_s of both shafts",
                                 "Luo et al., MSSP 119 (2019)", **NON_NEGATIVE)
    bearing_stiffness_x: float = spec(1e8, "N/m", "bearing stiffness K_bx (PLOA)",
                                       "Chaari et al. 2012", **POSITIVE)
    bearing_stiffness_y: float = spec(1e8, "N/m", "bearing stiffness K_by (LOA)",
                                       "Chaari et al. 2012", **POSITIVE)
    bearing_damping_x: float = spec(2.134e4, "N s/m", "bearing damping C_bx (PLOA)",
                                     "Luo et al. 2019", **NON_NEGATIVE)
    bearing_damping_y: float = spec(2.134e4, "N s/m", "bearing damping C_by (LOA)",
                                     "Luo et al. 2019", **NON_NEGATIVE)

    # --- mesh -----------------------------------------------------------------------------
    mesh_damping_ratio: float = spec(0.07, "-",
                                      "mesh damping ratio zeta: C_m(t) = 2 zeta sqrt(k_mean m_eq) "
                                      "K_m(t) / k_mean, m_eq the torsional equivalent mass",
                                      "typical value (docs/model.md)", low=0.0, high=1.0)
    stiffness_table: str = spec("", "path",
                                 "CSV of theta_g [rad], K_m [N/m] over one mesh period; empty: "
                                 "analytical potential energy method", "user")
    stiffness_points_per_zone: int = spec(64, "-",
                                           "tabulation points per contact zone of the analytical "
                                           "mesh stiffness", "numerics (chosen)", low=8, high=4096)

    # --- friction (Xu et al. 2007 EHL fit) ---------------------------------------------
    friction: str = spec("xu", "-", "sliding friction model: xu (EHL fit) or none",
                          "paper 2.4", choices=("xu", "none"))
    lubricant_viscosity: float = spec(
        0.029, "Pa s",
        "dynamic viscosity of the 75W-90 oil at the inlet temperature",
        "assumed: 70 degC, Walther (ASTM D341) interpolation of typical 75W-90 data "
        "(100 mm^2/s at 40 degC, 15 mm^2/s at 100 degC), density 870 kg/m^3",
        **POSITIVE, high=1.0)
    surface_roughness: float = spec(0.5e-6, "m", "composite RMS roughness S of the flanks",
                                     "assumed: ground gears", **POSITIVE, high=5e-6)

    # --- operating point (paper, Section 4) ---------------------------------------------
    load_torque: float = spec(20.0, "N m", "load torque M_L on the load side", "paper 4",
                               low=-1e4, high=1e4)
    mesh_frequency: float = spec(200.0, "Hz", "target mesh frequency (PID set point)",
                                  "paper 4", **POSITIVE, high=5000.0)
    speed_profile: str = spec("", "profile", "the mesh frequency against time: constant[:V], "
                               "ramp:V0:V1:DURATION[:START], steps:T=V,... or a CSV file "
                               "(t, mesh_frequency); empty: mesh_frequency throughout",
                               "physics/profiles.py")
    load_profile: str = spec("", "profile", "the load torque against time, written as "
                              "speed_profile (CSV: t, load_torque); empty: load_torque "
                              "throughout", "physics/profiles.py")

    # --- numerics and data acquisition ---------------------------------------------------
    time_step: float = spec(1.0 / 90000.0, "s",
                             "internal RK4 step (reduced to divide the sensor period): nine "
                             "steps per 10 kHz sample; the paper used 1e-6",
                             "measured: the largest divisor of 1e-4 s with a TE error below "
                             "1e-4 of TE p-p (8.0e-5; 1e-5 s gives 5.2e-5)", low=1e-7,
                             high=1e-4)
    sensor_rate: float = spec(10000.0, "Hz", "sensor and control rate",
                               "chosen: > 16x mesh order 3 (600 Hz)",
                               low=100.0, high=100000.0)
    start: str = spec("feedforward", "-",
                       "initial state: rest (standstill, no torque) or feedforward (static "
                       "equilibrium at the target speed, PID integrator preset)", "chosen",
                       choices=("rest", "feedforward"))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))
        _ = self.profiles  # a malformed profile is refused here, naming it

    @property
    def profiles(self) -> ProfileSchedule:
        """The set point's and the load's profiles (physics.profiles)."""
        return schedule_of(self.speed_profile, self.load_profile, self.mesh_frequency,
                           self.load_torque, self.teeth_gear, self.teeth_pinion)

    @property
    def at_start(self) -> RigParameters:
        """These parameters at t = 0 of their profiles (the plant's initial steady
        state and the PID's preset follow them)."""
        schedule = self.profiles
        return self.replace(mesh_frequency=schedule.speed.start,
                            load_torque=schedule.load.start, speed_profile="",
                            load_profile="")

    # Derived quantities used across the package --------------------------------------
    @property
    def pressure_angle(self) -> float:
        """Pressure angle alpha [rad]."""
        return math.radians(self.pressure_angle_deg)

    @property
    def sensor_period(self) -> float:
        """Sensor/control period [s]."""
        return 1.0 / self.sensor_rate

    @property
    def motor_side_inertia(self) -> float:
        """[kg m^2] the rig's inertia as the motor feels it, the gears' ratio squared
        reflecting the driven side: J_d + J_g + (J_p + J_L) (z_g / z_p)^2."""
        ratio = self.teeth_gear / self.teeth_pinion
        return (self.inertia_drive + self.inertia_gear
                + (self.inertia_pinion + self.inertia_load) * ratio**2)

    @property
    def substeps(self) -> int:
        """RK4 steps per sensor period: the step is reduced, never enlarged, to divide it."""
        return max(1, math.ceil(self.sensor_period / self.time_step * (1.0 - 1e-12)))

    @property
    def step(self) -> float:
        """Effective internal step [s] (divides the sensor period exactly)."""
        return self.sensor_period / self.substeps

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], origin: str = "configuration"
                     ) -> RigParameters:
        """Built from a parameter file's section (options.from_mapping)."""
        return from_mapping(cls, values, origin)

    def replace(self, **changes: Any) -> RigParameters:
        """A copy with some parameters changed (validated like the original)."""
        return RigParameters.from_mapping({**self.as_dict(), **changes})

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def parameter_table(cls: type = RigParameters) -> str:
    """options.parameter_table of the rig's parameters by default."""
    return options.parameter_table(cls)
