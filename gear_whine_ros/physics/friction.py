"""Sliding friction at one tooth contact (paper Section 2.4, eqs. 11-13).

Coefficient of friction: the EHL regression of Xu, Kahraman, Anderson & Maddock,
"A Physics-Based Approach to Predict the Friction Coefficient of EHL Contacts",
J. Mech. Des. 129 (2007), as docs/model.md writes it:

    mu = e^f Ph^b2 |SR|^b3 Ve^b6 nu0^b7 R^b8,
    f  = b1 + b4 |SR| Ph log10(nu0) + b5 e^(-|SR| Ph log10(nu0)) + b9 e^S

in the units of the fit: Ph maximum Hertzian pressure [GPa], nu0 dynamic viscosity
[cP], Ve entraining velocity [m/s], R effective radius of curvature [m], S composite
RMS roughness [um]. The functions here take and return SI units and convert inside.

Validity: the regression is a curve fit. This project clamps the inputs where the fit
degenerates: |SR| <= SR_MAX (mu grows without bound in |SR| otherwise) and
Ve >= VE_MIN (Ve^b6 with b6 < 0 diverges at standstill, e.g. when starting from
rest). At the operating point of the paper (Ph ~ 0.3 GPa, Ve ~ 0.45 m/s) mu is
0.02-0.04, inside the plausible band the sources give.

Sign convention (checked against eqs. 5-8 and 11): with the surface velocities
V_g = theta_g' rho_g - x_g' and V_p = theta_p' rho_p - x_p', sliding V_s = V_g - V_p and
rolling V_r = V_g + V_p (eq. 13), the friction force on the gear along +x is
F_fg = sgn(V_s) mu F_Ni and on the pinion F_fp = -F_fg (eq. 11); the moments are
F_fk rho_k (eq. 16). Their total power is -mu F |V_s| <= 0: friction only dissipates.
"""

from __future__ import annotations

import math

from gear_whine_ros.core.jit import kernel_inline, kernel_jit

# Xu et al. (2007) regression coefficients b1..b9 (docs/model.md, Sliding friction).
B1 = -8.916465
B2 = 1.03303
B3 = 1.036077
B4 = -0.354068
B5 = 2.812084
B6 = -0.100601
B7 = 0.752755
B8 = -0.390958
B9 = 0.620305

SR_MAX = 2.0  # project's clamp on |SR| (assumed validity limit of the fit)
VE_MIN = 0.05  # [m/s] project's floor on the entraining velocity (assumed)


@kernel_jit
def lubricant_constants(viscosity: float, roughness: float) -> tuple[float, float]:
    """The terms of the fit that depend only on the oil and the surfaces.

    Returns (log10(nu0 [cP]), b1 + b9 e^S + b7 ln(nu0 [cP])): computed once per run,
    not at every contact evaluation.
    """
    nu_cp = viscosity * 1e3  # cP
    return math.log10(nu_cp), B1 + B9 * math.exp(roughness * 1e6) + B7 * math.log(nu_cp)


@kernel_inline
def friction_coefficient(slide_roll: float, hertz_pressure: float, entraining_velocity: float,
                         radius: float, log10_viscosity: float, base: float) -> float:
    """mu of the Xu fit from the run constants of :func:`lubricant_constants` (SI inputs)."""
    sr = min(abs(slide_roll), SR_MAX)
    if sr <= 0.0 or hertz_pressure <= 0.0:
        return 0.0  # no sliding or no load: no friction (mu -> 0 at the pitch point)
    ph = hertz_pressure * 1e-9  # GPa
    ve = max(abs(entraining_velocity), VE_MIN)
    x = sr * ph * log10_viscosity
    # One exp of the summed logs instead of five pow calls: the same number, cheaper.
    return math.exp(
        base
        + B4 * x
        + B5 * math.exp(-x)
        + B2 * math.log(ph)
        + B3 * math.log(sr)
        + B6 * math.log(ve)
        + B8 * math.log(radius)
    )


@kernel_jit
def xu_friction_coefficient(
    slide_roll: float,
    hertz_pressure: float,
    entraining_velocity: float,
    viscosity: float,
    radius: float,
    roughness: float,
) -> float:
    """Coefficient of friction mu [-] of the Xu et al. (2007) EHL fit.

    Parameters
    ----------
    slide_roll : SR = 2 V_s / V_r [-] (eq. 12); its sign is ignored.
    hertz_pressure : maximum Hertzian pressure [Pa].
    entraining_velocity : Ve = (V_g + V_p) / 2 [m/s]; its sign is ignored.
    viscosity : dynamic viscosity nu0 of the lubricant [Pa s].
    radius : effective radius of curvature R [m].
    roughness : composite RMS roughness S [m].
    """
    lg, base = lubricant_constants(viscosity, roughness)
    return friction_coefficient(slide_roll, hertz_pressure, entraining_velocity, radius, lg, base)


def reduced_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """E* [Pa] = E / (2 (1 - nu^2)) of two bodies of one material (Johnson, eq. 4.45)."""
    return youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))


@kernel_inline
def hertz_pressure(normal_force: float, radius: float, face_width: float,
                   reduced_modulus: float) -> float:
    """Maximum Hertzian line-contact pressure [Pa]: sqrt(w E* / (pi R)), w = F / b.

    reduced_modulus E* = E / (2 (1 - nu^2)) for two bodies of one material
    (Johnson, Contact Mechanics, eq. 4.45). Zero for a non-positive load.
    """
    if normal_force <= 0.0:
        return 0.0
    return math.sqrt(normal_force / face_width * reduced_modulus / (math.pi * radius))


@kernel_inline
def contact_friction(
    normal_force: float,
    rho_g: float,
    rho_p: float,
    omega_g: float,
    omega_p: float,
    xdot_g: float,
    xdot_p: float,
    face_width: float,
    reduced_modulus: float,
    log10_viscosity: float,
    base: float,
) -> tuple[float, float, float]:
    """Friction at one contact: (F_fg along +x on the gear [N], mu [-], power loss [W]).

    rho_g, rho_p are the moment arms (eq. 14), which are also the involute radii of
    curvature of the two flanks at the contact, so R = rho_g rho_p / (rho_g + rho_p).
    log10_viscosity and base come from :func:`lubricant_constants`.
    """
    v_g = omega_g * rho_g - xdot_g
    v_p = omega_p * rho_p - xdot_p
    v_s = v_g - v_p
    v_r = v_g + v_p
    if v_r == 0.0 or normal_force <= 0.0:
        return 0.0, 0.0, 0.0
    radius = rho_g * rho_p / (rho_g + rho_p)
    ph = hertz_pressure(normal_force, radius, face_width, reduced_modulus)
    mu = friction_coefficient(2.0 * v_s / v_r, ph, 0.5 * v_r, radius, log10_viscosity, base)
    force = math.copysign(mu * normal_force, v_s) if v_s != 0.0 else 0.0
    return force, mu, mu * normal_force * abs(v_s)
