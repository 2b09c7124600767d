"""Compliance of one involute spur tooth and of one tooth pair (potential energy method).

A tooth pair in contact is a chain of springs in series along the line of action (LOA)::

    1/k = 1/k_h + sum over both gears of (1/k_b + 1/k_s + 1/k_a + 1/k_f)

with the Hertzian term of Yang & Lin (1987), the bending, shear and axial-compressive terms
of Tian (2004) (a cantilever of variable section, Yang & Lin 1987) and the fillet-foundation
term of Sainsot, Velex & Duverger (2004). The mesh stiffness is the sum of the pair
stiffnesses of the pairs in contact; that summation belongs to the caller.

Geometry of the modelled tooth (standard involute, no profile shift, no root fillet): the
tooth centreline is the y axis through the gear centre, h is the half tooth thickness. The
involute flank is written with Tian's parameter ``alpha`` (the angle between the flank
normal, i.e. the LOA through that flank point, and the perpendicular to the centreline)::

    y(alpha) = r_b [cos(alpha) + (alpha + alpha_2) sin(alpha)]
    h(alpha) = r_b [(alpha + alpha_2) cos(alpha) - sin(alpha)]
    alpha_2  = pi / (2 z) + inv(alpha_0)      half tooth angle on the base circle

The cantilever starts at the REAL root circle r_f = r - h_f* m (Chen & Shao 2011 type
correction). If r_f > r_b (z > about 42 at 20 deg) the involute is followed down to the root
circle. If r_f < r_b (small tooth counts) the flank between root and base circle is taken as a
straight line parallel to the centreline, of half thickness r_b sin(alpha_2), as Tian (2004) and
Chen & Shao (2011) do. The true trochoidal root fillet is not modelled.

Bending, shear and axial integrals are evaluated in production by the substitution
dy = r_b (alpha + alpha_2) cos(alpha) d(alpha) with a fixed Gauss-Legendre rule (the integrands
are smooth), the straight segment in closed form. The tests check them against a direct
quadrature over y with h(y) from the polar involute.

Material model: the beam terms use E and G = E / (2 (1 + nu)) as in Tian (2004), i.e. plane
stress; no plane-strain E / (1 - nu^2) correction is applied.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

__all__ = [
    "SAINSOT_H_F_RANGE",
    "SAINSOT_THETA_F_RANGE",
    "SainsotRangeWarning",
    "hertz_compliance",
    "iso6336_mesh_stiffness",
    "pair_stiffness",
    "tooth_compliances",
]

# Shear-energy coefficient of a rectangular section, Yang & Lin (1987), Tian (2004).
_SHEAR_FACTOR = 1.2

# Gauss-Legendre order for the integrals in Tian's parameter: the integrands are smooth and
# bounded (h > 0 over the whole cantilever), 48 nodes reach ~1e-12 relative accuracy.
_GAUSS_T, _GAUSS_W = np.polynomial.legendre.leggauss(48)

# Sainsot, Velex & Duverger (2004), J. Mech. Des. 126(4) 748-752, Table 1, fit of the
# fillet-foundation deflection: X* = A/theta_f^2 + B h_f^2 + C h_f/theta_f + D/theta_f + E h_f + F.
# Rows L*, M*, P*, Q*; columns A..F (Sainsot et al. 2004, as docs/model.md tabulates them).
_SAINSOT_COEFFICIENTS = np.array(
    [
        [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],  # L*
        [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],  # M*
        [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],  # P*
        [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],  # Q*
    ]
)
# Range of the gear bodies Sainsot et al. (2004) fitted on (also the range checked by the
# ROSS GearElementTVMS implementation): 1.4 <= h_f <= 7 and 0.01 <= theta_f <= 0.12 rad.
SAINSOT_H_F_RANGE = (1.4, 7.0)
SAINSOT_THETA_F_RANGE = (0.01, 0.12)

# ISO 6336-1:2006, 9.3.2 (method B), flexibility of a pair q' = C1 + C2/z_n1 + C3/z_n2
# [mm um/N] for zero profile shift (the x-dependent terms C4..C9 vanish).
_ISO_C1, _ISO_C2, _ISO_C3 = 0.04723, 0.15551, 0.25791
_ISO_C_M = 0.8  # ISO 6336-1, 9.3.2: theoretical-to-measured correction factor
_ISO_C_R = 1.0  # ISO 6336-1, 9.3.2: gear blank factor, solid disc blanks
_ISO_C_B = 0.975  # ISO 6336-1, 9.3.2: basic rack factor, h_fP = 1.25 m, alpha_P = 20 deg
_MM_UM = 1e-9  # 1 mm * 1 um in m^2: converts q' [mm um/N] to [m^2/N]


class SainsotRangeWarning(UserWarning):
    """The Sainsot (2004) fillet-foundation fit is used outside its fitted range."""


@dataclass(frozen=True)
class _ToothGeometry:
    """Radii [m] and angles [rad] of the modelled tooth (see module docstring)."""

    base_radius: float
    root_radius: float
    tip_radius: float
    half_base_angle: float  # alpha_2
    alpha_start: float  # Tian parameter where the involute part of the cantilever starts
    root_half_angle: float  # theta_f: tooth centreline to the flank/root-circle junction
    straight_length: float  # length along y of the straight flank below the base circle [m]


def _involute(angle: np.ndarray | float) -> np.ndarray | float:
    return np.tan(angle) - angle


def _tooth_geometry(
    teeth: int,
    module: float,
    pressure_angle: float,
    addendum_coefficient: float,
    dedendum_coefficient: float,
) -> _ToothGeometry:
    pitch_radius = 0.5 * teeth * module
    base_radius = pitch_radius * np.cos(pressure_angle)
    root_radius = pitch_radius - dedendum_coefficient * module
    tip_radius = pitch_radius + addendum_coefficient * module
    if root_radius <= 0.0:
        raise ValueError(
            f"root radius {root_radius:.4g} m <= 0 for teeth={teeth}, module={module}, "
            f"dedendum_coefficient={dedendum_coefficient}"
        )
    half_base_angle = np.pi / (2 * teeth) + _involute(pressure_angle)
    if root_radius >= base_radius:
        # Involute down to the real root circle: Tian parameter at r = r_f.
        alpha_start = np.sqrt((root_radius / base_radius) ** 2 - 1.0) - half_base_angle
        root_pressure_angle = np.arccos(base_radius / root_radius)
        root_half_angle = half_base_angle - _involute(root_pressure_angle)
        straight_length = 0.0
    else:
        # Straight flank parallel to the centreline between root and base circle
        # (Tian 2004, Chen & Shao 2011).
        alpha_start = -half_base_angle
        half_width = base_radius * np.sin(half_base_angle)
        root_half_angle = np.arcsin(half_width / root_radius)
        base_height = base_radius * np.cos(half_base_angle)
        straight_length = base_height - root_radius * np.cos(root_half_angle)
    return _ToothGeometry(
        base_radius=float(base_radius),
        root_radius=float(root_radius),
        tip_radius=float(tip_radius),
        half_base_angle=float(half_base_angle),
        alpha_start=float(alpha_start),
        root_half_angle=float(root_half_angle),
        straight_length=float(straight_length),
    )


def _flank(alpha: np.ndarray, base_radius: float, half_base_angle: float):
    """Height y along the centreline and half thickness h [m] at Tian parameter alpha."""
    roll = alpha + half_base_angle
    y = base_radius * (np.cos(alpha) + roll * np.sin(alpha))
    h = base_radius * (roll * np.cos(alpha) - np.sin(alpha))
    return y, h


def _sainsot_coefficients(h_f: float, theta_f: float) -> np.ndarray:
    """L*, M*, P*, Q* of Sainsot et al. (2004) for h_f = r_f / r_int and theta_f [rad]."""
    basis = np.array([1 / theta_f**2, h_f**2, h_f / theta_f, 1 / theta_f, h_f, 1.0])
    return _SAINSOT_COEFFICIENTS @ basis


def hertz_compliance(youngs_modulus: float, poisson_ratio: float, face_width: float) -> float:
    """Hertzian contact compliance of a tooth pair, same material both gears.

    1/k_h = 4 (1 - nu^2) / (pi E L) (Yang & Lin 1987): independent of load and of the
    position of the contact.

    Parameters
    ----------
    youngs_modulus : float
        Young's modulus E [Pa].
    poisson_ratio : float
        Poisson's ratio nu [-].
    face_width : float
        Contact (face) width L [m].

    Returns
    -------
    float
        Compliance 1/k_h [m/N].
    """
    if youngs_modulus <= 0.0 or face_width <= 0.0 or not 0.0 <= poisson_ratio < 0.5:
        raise ValueError(
            f"need E > 0, L > 0, 0 <= nu < 0.5; got E={youngs_modulus}, L={face_width}, "
            f"nu={poisson_ratio}"
        )
    return 4.0 * (1.0 - poisson_ratio**2) / (np.pi * youngs_modulus * face_width)


def tooth_compliances(
    teeth: int,
    module: float,
    pressure_angle: float,
    face_width: float,
    youngs_modulus: float,
    poisson_ratio: float,
    bore_radius: float,
    contact_radius: np.ndarray,
    addendum_coefficient: float = 1.0,
    dedendum_coefficient: float = 1.25,
) -> dict[str, np.ndarray]:
    """Compliances of ONE tooth loaded along the line of action at the given contact radii.

    The normal force acts along the LOA at the contact point; at the tooth centreline it is
    decomposed into a component F cos(alpha_1) perpendicular to the centreline (bending,
    shear) and F sin(alpha_1) along it (compression, plus the moment of its offset h_1),
    alpha_1 = sqrt((r / r_b)^2 - 1) - alpha_2 being the load angle (Tian 2004).

    Parameters
    ----------
    teeth : int
        Number of teeth z [-].
    module : float
        Module m [m].
    pressure_angle : float
        Reference pressure angle alpha_0 [rad].
    face_width : float
        Face width L [m].
    youngs_modulus : float
        Young's modulus E [Pa].
    poisson_ratio : float
        Poisson's ratio nu [-] (shear modulus G = E / (2 (1 + nu))).
    bore_radius : float
        Bore (hub inner) radius r_int [m], used by the fillet-foundation term.
    contact_radius : numpy.ndarray
        Radii of the contact point [m], between max(r_b, r_f) and the tip radius.
    addendum_coefficient : float, optional
        Addendum in modules [-], default 1.
    dedendum_coefficient : float, optional
        Dedendum in modules [-], default 1.25 (root radius r_f = r - 1.25 m).

    Returns
    -------
    dict[str, numpy.ndarray]
        ``'bending'``, ``'shear'``, ``'axial'``, ``'fillet'``: compliances 1/k [m/N], same
        shape as ``contact_radius``.

    Warns
    -----
    SainsotRangeWarning
        Once per call, when h_f = r_f / r_int or theta_f lies outside the range of the
        Sainsot (2004) fit (1.4 <= h_f <= 7, 0.01 <= theta_f <= 0.12 rad).

    Raises
    ------
    ValueError
        If a contact radius lies below max(r_b, r_f) or above the tip radius, or the bore
        is not inside the root circle.

    Notes
    -----
    Fillet foundation (Sainsot et al. 2004)::

        1/k_f = cos^2(alpha_1) / (E L) [L* (u_f/S_f)^2 + M* (u_f/S_f) + P* (1 + Q* tan^2 alpha_1)]

    u_f = r_b / cos(alpha_1) - r_f is the distance from the root circle to the point where the
    load line crosses the tooth centreline, S_f = 2 r_f theta_f the tooth thickness (arc) at the
    root circle, theta_f the angle from the centreline to the junction of the modelled flank
    with the root circle, h_f = r_f / r_int. The true junction of the rack-generated fillet
    lies further out (theta_f ~30 % larger at z = 48..70); using it would raise the mean mesh
    stiffness of the 70/48 pair by ~7 %.
    """
    geometry = _tooth_geometry(
        teeth, module, pressure_angle, addendum_coefficient, dedendum_coefficient
    )
    r_b, r_f = geometry.base_radius, geometry.root_radius
    alpha_2 = geometry.half_base_angle
    radius = np.asarray(contact_radius, dtype=float)
    lowest = max(r_b, r_f)
    tolerance = 1e-9 * geometry.tip_radius
    if np.any(radius < lowest - tolerance) or np.any(radius > geometry.tip_radius + tolerance):
        raise ValueError(
            f"contact radius must lie in [{lowest:.6g}, {geometry.tip_radius:.6g}] m "
            f"(max(r_b, r_f) to tip) for teeth={teeth}; got "
            f"[{radius.min():.6g}, {radius.max():.6g}] m"
        )
    if not 0.0 < bore_radius < r_f:
        raise ValueError(f"bore_radius must lie in (0, r_f={r_f:.6g}) m; got {bore_radius}")
    radius = np.clip(radius, lowest, geometry.tip_radius)

    E, L = youngs_modulus, face_width
    G = E / (2.0 * (1.0 + poisson_ratio))
    alpha_1 = np.sqrt((radius / r_b) ** 2 - 1.0) - alpha_2
    cos_1, sin_1 = np.cos(alpha_1), np.sin(alpha_1)
    d, h_1 = _flank(alpha_1, r_b, alpha_2)

    # Involute part: substitution dy = r_b (alpha + alpha_2) cos(alpha) d(alpha).
    half_span = 0.5 * (alpha_1 - geometry.alpha_start)[..., None]
    alpha = geometry.alpha_start + half_span * (_GAUSS_T + 1.0)
    weight = half_span * _GAUSS_W * r_b * (alpha + alpha_2) * np.cos(alpha)
    y, h = _flank(alpha, r_b, alpha_2)
    arm = cos_1[..., None] * (d[..., None] - y) - (h_1 * sin_1)[..., None]
    inertia = 2.0 / 3.0 * h**3 * L
    area = 2.0 * h * L
    bending = np.sum(weight * arm**2 / (E * inertia), axis=-1)
    inverse_area = np.sum(weight / area, axis=-1)  # integral of dy / A_y [1/m]

    if geometry.straight_length > 0.0:
        # Constant section: the bending arm is linear in y, so its square integrates exactly.
        h_b = r_b * np.sin(alpha_2)
        y_base = r_b * np.cos(alpha_2)
        y_root = y_base - geometry.straight_length
        arm_root = cos_1 * (d - y_root) - h_1 * sin_1
        arm_base = cos_1 * (d - y_base) - h_1 * sin_1
        bending = bending + (arm_root**3 - arm_base**3) / (3.0 * cos_1) / (
            E * 2.0 / 3.0 * h_b**3 * L
        )
        inverse_area = inverse_area + geometry.straight_length / (2.0 * h_b * L)

    shear = _SHEAR_FACTOR * cos_1**2 / G * inverse_area
    axial = sin_1**2 / E * inverse_area

    theta_f = geometry.root_half_angle
    h_f = r_f / bore_radius
    if not (
        SAINSOT_H_F_RANGE[0] <= h_f <= SAINSOT_H_F_RANGE[1]
        and SAINSOT_THETA_F_RANGE[0] <= theta_f <= SAINSOT_THETA_F_RANGE[1]
    ):
        warnings.warn(
            f"Sainsot (2004) fillet-foundation fit used outside its range for teeth={teeth}: "
            f"h_f = r_f/r_int = {h_f:.3f} (fitted {SAINSOT_H_F_RANGE}), theta_f = "
            f"{theta_f:.4f} rad (fitted {SAINSOT_THETA_F_RANGE})",
            SainsotRangeWarning,
            stacklevel=2,
        )
    l_star, m_star, p_star, q_star = _sainsot_coefficients(h_f, theta_f)
    ratio = (r_b / cos_1 - r_f) / (2.0 * r_f * theta_f)  # u_f / S_f
    fillet = (
        cos_1**2
        / (E * L)
        * (l_star * ratio**2 + m_star * ratio + p_star * (1.0 + q_star * np.tan(alpha_1) ** 2))
    )
    return {"bending": bending, "shear": shear, "axial": axial, "fillet": fillet}


def pair_stiffness(
    gear: dict, pinion: dict, rho_gear: np.ndarray, line_of_action_length: float
) -> np.ndarray:
    """Stiffness of one tooth pair in contact, along the line of action.

    1/k = 1/k_h + sum over gear and pinion of (1/k_b + 1/k_s + 1/k_a + 1/k_f).

    Parameters
    ----------
    gear, pinion : dict
        Keyword arguments of :func:`tooth_compliances` except ``contact_radius``: ``teeth``,
        ``module`` [m], ``pressure_angle`` [rad], ``face_width`` [m], ``youngs_modulus`` [Pa],
        ``poisson_ratio`` [-], ``bore_radius`` [m], optional ``addendum_coefficient`` and
        ``dedendum_coefficient`` [-]. Both must be of the same material (Hertz term).
    rho_gear : numpy.ndarray
        Distance [m] along the LOA from the gear's base-circle tangent point to the contact
        point; the gear contact radius is sqrt(r_b,gear^2 + rho_gear^2).
    line_of_action_length : float
        Distance [m] between the two base-circle tangent points (AE); the pinion's distance
        is ``line_of_action_length - rho_gear``.

    Returns
    -------
    numpy.ndarray
        Pair stiffness k [N/m], same shape as ``rho_gear``.
    """
    if (gear["youngs_modulus"], gear["poisson_ratio"]) != (
        pinion["youngs_modulus"],
        pinion["poisson_ratio"],
    ):
        raise ValueError("the Hertz term of Yang & Lin (1987) assumes one material for both gears")
    rho_gear = np.asarray(rho_gear, dtype=float)
    total = hertz_compliance(
        gear["youngs_modulus"],
        gear["poisson_ratio"],
        min(gear["face_width"], pinion["face_width"]),  # the contact spans the common width
    )
    for wheel, rho in ((gear, rho_gear), (pinion, line_of_action_length - rho_gear)):
        base_radius = 0.5 * wheel["teeth"] * wheel["module"] * np.cos(wheel["pressure_angle"])
        terms = tooth_compliances(**wheel, contact_radius=np.hypot(base_radius, rho))
        total = total + sum(terms.values())
    return 1.0 / total


def iso6336_mesh_stiffness(
    teeth_1: int, teeth_2: int, face_width: float, contact_ratio: float
) -> dict[str, float]:
    """ISO 6336-1 (method B) single and mesh stiffness of a standard spur pair.

    Standard basic rack (C_B = 0.975), solid blanks (C_R = 1), no profile shift, spur
    (cos beta = 1), and the load factor taken as 1 (i.e. F_t K_A / b >= 100 N/mm: below that
    ISO scales c' by (F_t K_A / b / 100)^0.25, not applied here).

    Parameters
    ----------
    teeth_1, teeth_2 : int
        Tooth counts [-]; ISO's z_n1 is the pinion, so the smaller count is used as z_n1.
    face_width : float
        Face width b [m].
    contact_ratio : float
        Transverse contact ratio eps_alpha [-].

    Returns
    -------
    dict[str, float]
        ``'q_prime'`` minimum flexibility of a pair [m^2/N] (mm um/N * 1e-9), ``'c_prime'``
        single stiffness [N/(m m)], ``'c_gamma_alpha'`` mesh stiffness
        c' (0.75 eps_alpha + 0.25) [N/(m m)], ``'mean'`` = c_gamma_alpha b [N/m].
    """
    z_n1, z_n2 = sorted((teeth_1, teeth_2))
    q_prime = (_ISO_C1 + _ISO_C2 / z_n1 + _ISO_C3 / z_n2) * _MM_UM
    c_prime = _ISO_C_M * _ISO_C_R * _ISO_C_B / q_prime
    c_gamma_alpha = c_prime * (0.75 * contact_ratio + 0.25)  # ISO 6336-1, 9.3.2
    return {
        "q_prime": q_prime,
        "c_prime": c_prime,
        "c_gamma_alpha": c_gamma_alpha,
        "mean": c_gamma_alpha * face_width,
    }
