"""Geometry of the spur gear pair along the line of action (paper eqs. 14-15, Fig. 4).

Points on the line of action (LOA), measured from A, the tangent point on the gear's
(driver's) base circle, towards E, the tangent point on the pinion's base circle:
B where contact starts (the pinion's tip meets the gear flank), C the pitch point, D
where contact ends (the gear's tip). A pair's contact-point parameter xi is its travel
from B divided by the base pitch sigma (Pedrero); it runs from 0 to the contact ratio.

Mesh position: s = mod(r_bg theta_g, sigma) is the travel of the newest pair in
contact, so theta_g = 0 is the instant a pair enters contact at B. For 1 < eps < 2 a
mesh period has two contact zones:

* zone 0, double contact, s in [0, (eps - 1) sigma): newest pair at xi = s / sigma,
  older pair at xi + 1;
* zone 1, single contact, s in [(eps - 1) sigma, sigma): one pair at xi = s / sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.physics.parameters import RigParameters

DOUBLE_CONTACT = 0
SINGLE_CONTACT = 1


@dataclass(frozen=True)
class GearGeometry:
    """Derived geometry of the pair [m, rad]. Build with :func:`gear_geometry`."""

    pitch_radius_gear: float
    pitch_radius_pinion: float
    base_radius_gear: float
    base_radius_pinion: float
    tip_radius_gear: float
    tip_radius_pinion: float
    root_radius_gear: float
    root_radius_pinion: float
    base_pitch: float  # sigma
    ab: float  # A to start of contact B (eq. 15)
    ae: float  # A to E, the whole LOA between the tangent points (eq. 15)
    ac: float  # A to the pitch point C
    ad: float  # A to end of contact D
    contact_ratio: float  # eps_alpha = BD / sigma
    mesh_angle: float  # gear rotation per mesh period, 2 pi / z_g [rad]

    @property
    def pitch_xi(self) -> float:
        """xi of the pitch point C, where sliding reverses."""
        return (self.ac - self.ab) / self.base_pitch

    @property
    def single_start(self) -> float:
        """Mesh position s [m] where single contact begins, (eps - 1) sigma."""
        return (self.contact_ratio - 1.0) * self.base_pitch

    @property
    def single_start_angle(self) -> float:
        """Mesh angle [rad] of gear rotation where single contact begins."""
        return self.single_start / self.base_radius_gear

    @property
    def pitch_event_angle(self) -> float:
        """Mesh angle [rad] at which a pair crosses the pitch point (sliding reverses).

        The newest pair crosses it if xi_C < 1, otherwise the older pair (at xi + 1).
        """
        xi = self.pitch_xi if self.pitch_xi < 1.0 else self.pitch_xi - 1.0
        return xi * self.base_pitch / self.base_radius_gear

    def zone_of(self, s: np.ndarray | float) -> np.ndarray:
        """Contact zone (0 double, 1 single) at mesh position(s) s in [0, sigma)."""
        return np.where(np.asarray(s) < self.single_start, DOUBLE_CONTACT, SINGLE_CONTACT)

    def mesh_position(self, theta_gear: np.ndarray | float) -> np.ndarray:
        """s = mod(r_bg theta_g, sigma) [m]: travel of the newest pair from B."""
        return np.mod(self.base_radius_gear * np.asarray(theta_gear), self.base_pitch)

    def moment_arms(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Friction moment arms (rho_g, rho_p) [m] of a contact at xi (eq. 14).

        rho_g = AB + xi sigma is the distance from A; rho_p = AE - rho_g from E.
        They are also the involute radii of curvature at the contact point.
        """
        rho_g = self.ab + np.asarray(xi) * self.base_pitch
        return rho_g, self.ae - rho_g

    def contact_radii(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Radii [m] from each gear centre to the contact point at xi."""
        rho_g, rho_p = self.moment_arms(xi)
        return (np.hypot(self.base_radius_gear, rho_g), np.hypot(self.base_radius_pinion, rho_p))

    def pairs_in_contact(self, theta_gear: float) -> list[float]:
        """xi of every pair in contact at the gear angle (newest first)."""
        s = float(self.mesh_position(theta_gear))
        xi = s / self.base_pitch
        return [xi, xi + 1.0] if s < self.single_start else [xi]


def gear_geometry(p: RigParameters) -> GearGeometry:
    """Geometry of the pair from the parameters; refuses contact ratios outside (1, 2).

    Raises
    ------
    ParameterError
        When the contact ratio is not in (1, 2): the two-zone mesh model (and
        Pedrero's load sharing in its approximate form) assumes one or two pairs.
    """
    alpha = p.pressure_angle
    m = p.module
    r_g = p.teeth_gear * m / 2.0
    r_p = p.teeth_pinion * m / 2.0
    a = p.addendum_coefficient * m
    rb_g = r_g * math.cos(alpha)
    rb_p = r_p * math.cos(alpha)
    sigma = math.pi * m * math.cos(alpha)
    ae = (r_p + r_g) * math.sin(alpha)  # eq. 15
    ab = ae - math.sqrt((r_p + a) ** 2 - rb_p**2)  # eq. 15: the pinion's tip starts contact
    ad = math.sqrt((r_g + a) ** 2 - rb_g**2)
    ac = r_g * math.sin(alpha)
    eps = (ad - ab) / sigma
    if ab <= 0.0 or ad >= ae:
        raise ParameterError(
            "gear geometry (teeth_gear, teeth_pinion, module, pressure_angle_deg, "
            "addendum_coefficient): the contact path reaches past a base-circle tangent "
            "point (interference); allowed: 0 < AB and AD < AE"
        )
    if not 1.0 < eps < 2.0:
        raise ParameterError(
            f"gear geometry: contact ratio {eps:.3f} is outside the allowed range (1, 2) "
            "(parameters teeth_gear, teeth_pinion, module, pressure_angle_deg, "
            "addendum_coefficient)"
        )
    d = p.dedendum_coefficient * m
    for name, bore, root in (("bore_diameter_gear", p.bore_diameter_gear, r_g - d),
                             ("bore_diameter_pinion", p.bore_diameter_pinion, r_p - d)):
        if bore >= 2.0 * root:
            raise ParameterError(
                f"parameter '{name}' = {bore:g} m is outside the allowed range "
                f"(0, {2.0 * root:g}) m: the bore must lie inside the root circle"
            )
    return GearGeometry(
        pitch_radius_gear=r_g,
        pitch_radius_pinion=r_p,
        base_radius_gear=rb_g,
        base_radius_pinion=rb_p,
        tip_radius_gear=r_g + a,
        tip_radius_pinion=r_p + a,
        root_radius_gear=r_g - d,
        root_radius_pinion=r_p - d,
        base_pitch=sigma,
        ab=ab,
        ae=ae,
        ac=ac,
        ad=ad,
        contact_ratio=eps,
        mesh_angle=2.0 * math.pi / p.teeth_gear,
    )
