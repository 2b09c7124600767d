"""Tooth and pair compliance (potential energy method) against independent computations.

The reference values here are computed without the module's geometry: the tooth half
thickness h(y) comes from the polar involute (root-finding r cos(psi(r)) = y), the load angle
from the pressure angle at the contact radius, and the integrals by adaptive quadrature over
the height y along the tooth centreline.
"""

import warnings

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from gear_whine_ros.physics.tooth_stiffness import (
    SainsotRangeWarning,
    hertz_compliance,
    iso6336_mesh_stiffness,
    pair_stiffness,
    tooth_compliances,
)

# The pair of the paper (70-tooth driving gear, 48-tooth pinion) with the assumed
# face width, bore and steel of docs/model.md.
MODULE = 2e-3  # [m]
ALPHA = np.radians(20.0)  # [rad]
FACE = 20e-3  # [m]
BORE = 10e-3  # [m] radius of the 20 mm bore
E = 206e9  # [Pa]
NU = 0.3  # [-]
COMMON = {
    "module": MODULE,
    "pressure_angle": ALPHA,
    "face_width": FACE,
    "youngs_modulus": E,
    "poisson_ratio": NU,
    "bore_radius": BORE,
}
GEAR = {"teeth": 70, **COMMON}
PINION = {"teeth": 48, **COMMON}
# A 20-tooth gear has its root circle below the base circle (straight flank segment).
SMALL = {"teeth": 20, **COMMON, "bore_radius": 5e-3}

# Pair geometry from the brief (gear drives; contact starts at the pinion's tip).
R_G, R_P = 0.5 * 70 * MODULE, 0.5 * 48 * MODULE
R_BG, R_BP = R_G * np.cos(ALPHA), R_P * np.cos(ALPHA)
SIGMA = np.pi * MODULE * np.cos(ALPHA)  # base pitch [m]
AE = (R_P + R_G) * np.sin(ALPHA)
AB = AE - np.sqrt((R_P + MODULE) ** 2 - R_BP**2)
AD = np.sqrt((R_G + MODULE) ** 2 - R_BG**2)
EPS = (AD - AB) / SIGMA

N_PER_MM_UM = 1e9  # 1 N/(mm um) in N/m^2


class _Tooth:
    """Independent geometry of the modelled tooth from the polar involute."""

    def __init__(self, teeth: int, module: float = MODULE, alpha: float = ALPHA) -> None:
        self.teeth = teeth
        self.r = 0.5 * teeth * module
        self.r_b = self.r * np.cos(alpha)
        self.r_f = self.r - 1.25 * module
        self.r_a = self.r + module
        self.half_angle_pitch = np.pi / (2 * teeth)  # half tooth angle on the pitch circle
        self.inv_alpha = np.tan(alpha) - alpha
        if self.r_f >= self.r_b:
            self.y_root = self.r_f * np.cos(self.psi(self.r_f))
            self.theta_f = self.psi(self.r_f)
        else:
            h_b = self.r_b * np.sin(self.psi(self.r_b))
            self.theta_f = np.arcsin(h_b / self.r_f)
            self.y_root = self.r_f * np.cos(self.theta_f)
        self.r_low = max(self.r_b, self.r_f)
        self.y_low = self.r_low * np.cos(self.psi(self.r_low))

    def psi(self, r: float) -> float:
        """Angle from the centreline to the flank at radius r (polar involute)."""
        pressure = np.arccos(self.r_b / r)
        return self.half_angle_pitch + self.inv_alpha - (np.tan(pressure) - pressure)

    def half_thickness(self, y: float) -> float:
        if y <= self.y_low:  # straight flank below the base circle, or the root itself
            return self.r_low * np.sin(self.psi(self.r_low))
        r = brentq(lambda s: s * np.cos(self.psi(s)) - y, self.r_low, self.r_a * 1.01, xtol=1e-15)
        return r * np.sin(self.psi(r))

    def contact(self, r_c: float) -> tuple[float, float, float]:
        """Height d, half thickness h_1 and load angle alpha_1 at contact radius r_c."""
        psi = self.psi(r_c)
        return r_c * np.cos(psi), r_c * np.sin(psi), np.arccos(self.r_b / r_c) - psi


def _direct_beam_compliances(tooth: _Tooth, r_c: float) -> dict[str, float]:
    d, h_1, alpha_1 = tooth.contact(r_c)
    G = E / (2 * (1 + NU))
    points = [tooth.y_low] if tooth.y_low > tooth.y_root else None

    def integrate(f):
        return quad(f, tooth.y_root, d, points=points, epsabs=0.0, epsrel=1e-10, limit=200)[0]

    def bending(y):
        arm = np.cos(alpha_1) * (d - y) - h_1 * np.sin(alpha_1)
        return arm**2 / (E * 2.0 / 3.0 * tooth.half_thickness(y) ** 3 * FACE)

    def inverse_area(y):
        return 1.0 / (2.0 * tooth.half_thickness(y) * FACE)

    area_integral = integrate(inverse_area)
    return {
        "bending": integrate(bending),
        "shear": 1.2 * np.cos(alpha_1) ** 2 / G * area_integral,
        "axial": np.sin(alpha_1) ** 2 / E * area_integral,
    }


def test_geometry_of_the_pair_matches_the_brief():
    assert pytest.approx(1.78, abs=0.01) == EPS
    assert _Tooth(48).r_f > _Tooth(48).r_b
    assert _Tooth(70).r_f > _Tooth(70).r_b
    assert _Tooth(20).r_f < _Tooth(20).r_b


def test_hertz_compliance_equals_closed_form():
    expected = 4 * (1 - NU**2) / (np.pi * E * FACE)
    assert hertz_compliance(E, NU, FACE) == pytest.approx(expected, rel=1e-12)
    assert hertz_compliance(E, NU, FACE) == pytest.approx(2.8123e-10, rel=1e-4)


@pytest.mark.parametrize("wheel", [GEAR, PINION, SMALL], ids=["z70", "z48", "z20"])
def test_beam_terms_match_direct_quadrature_over_tooth_height(wheel):
    tooth = _Tooth(wheel["teeth"])
    radii = np.linspace(tooth.r_low, tooth.r_a, 7)[1:]  # up to the tip, through the pitch circle
    radii = np.append(radii, tooth.r)
    production = tooth_compliances(**wheel, contact_radius=radii)
    for i, r_c in enumerate(radii):
        direct = _direct_beam_compliances(tooth, r_c)
        for key, value in direct.items():
            assert production[key][i] == pytest.approx(value, rel=5e-3), (key, r_c)


def test_fillet_term_matches_sainsot_polynomial_recomputed():
    # Sainsot et al. (2004) coefficients, typed again from docs/model.md.
    table = {
        "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
        "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
        "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
        "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
    }
    tooth = _Tooth(48)
    r_c = tooth.r + 0.3 * MODULE
    d, h_1, alpha_1 = tooth.contact(r_c)
    h_f, theta = tooth.r_f / BORE, tooth.theta_f
    x = {
        k: a / theta**2 + b * h_f**2 + c * h_f / theta + dd / theta + e * h_f + f
        for k, (a, b, c, dd, e, f) in table.items()
    }
    # Load line crosses the centreline h_1 tan(alpha_1) below the contact point.
    u_f = d - h_1 * np.tan(alpha_1) - tooth.r_f
    s_f = 2 * tooth.r_f * theta
    expected = (
        np.cos(alpha_1) ** 2
        / (E * FACE)
        * (
            x["L"] * (u_f / s_f) ** 2
            + x["M"] * (u_f / s_f)
            + x["P"] * (1 + x["Q"] * np.tan(alpha_1) ** 2)
        )
    )
    got = tooth_compliances(**PINION, contact_radius=np.array([r_c]))["fillet"][0]
    assert got == pytest.approx(expected, rel=1e-9)
    assert 1e-9 < got < 5e-9  # [m/N]: the dominant tooth term for this bore


@pytest.mark.parametrize("wheel", [GEAR, PINION], ids=["z70", "z48"])
def test_no_sainsot_warning_inside_fitted_range(wheel):
    # This pair is inside: h_f = 6.75 (z70) and 4.55 (z48), theta_f = 0.033 and 0.047 rad.
    tooth = _Tooth(wheel["teeth"])
    assert 1.4 <= tooth.r_f / BORE <= 7.0
    assert 0.01 <= tooth.theta_f <= 0.12
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tooth_compliances(**wheel, contact_radius=np.array([tooth.r, tooth.r_a]))


@pytest.mark.parametrize(
    "wheel",
    [
        {**GEAR, "bore_radius": 4e-3},  # h_f = 67.5 / 4 = 16.9 > 7
        {**COMMON, "teeth": 300, "bore_radius": 0.1},  # theta_f = 0.0083 rad < 0.01
    ],
    ids=["h_f_too_large", "theta_f_too_small"],
)
def test_sainsot_warning_once_outside_fitted_range(wheel):
    tooth = _Tooth(wheel["teeth"])
    radii = np.linspace(tooth.r, tooth.r_a, 5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tooth_compliances(**wheel, contact_radius=radii)
    assert [w.category for w in caught] == [SainsotRangeWarning]


def test_contact_outside_the_flank_is_rejected():
    tooth = _Tooth(48)
    with pytest.raises(ValueError, match="contact radius"):
        tooth_compliances(**PINION, contact_radius=np.array([tooth.r_a * 1.001]))
    with pytest.raises(ValueError, match="contact radius"):
        tooth_compliances(**PINION, contact_radius=np.array([tooth.r_f * 0.999]))


@pytest.mark.parametrize("wheel", [GEAR, PINION, SMALL], ids=["z70", "z48", "z20"])
def test_bending_compliance_grows_toward_the_tip(wheel):
    tooth = _Tooth(wheel["teeth"])
    # Below the radius where the load angle alpha_1 is zero the axial component turns to
    # tension and its offset moment adds to the bending moment, so 1/k_b dips there. Only
    # the z20 flank reaches that low (z48, z70: alpha_1 > 0 already at the root circle).
    r_zero_load_angle = tooth.r_b * np.hypot(1.0, tooth.psi(tooth.r_b))
    radii = np.linspace(max(tooth.r_low, r_zero_load_angle), tooth.r_a, 60)
    bending = tooth_compliances(**wheel, contact_radius=radii)["bending"]
    assert np.all(np.diff(bending) > 0.0)
    assert bending[-1] > 3.0 * bending[len(radii) // 2]  # lever arm ~ doubles: I ~ cubic


def test_pair_stiffness_positive_and_finite_along_the_contact_path():
    rho = np.linspace(AB, AD, 401)
    k = pair_stiffness(GEAR, PINION, rho, AE)
    assert np.all(np.isfinite(k))
    assert np.all(k > 0.0)
    # Physically plausible magnitude for module 2 mm, 20 mm face [N/m].
    assert 5e7 < k.min() < k.max() < 5e8


def _mesh_stiffness_over_one_period(n: int = 800) -> tuple[np.ndarray, np.ndarray]:
    """K_m [N/m] at n positions over one base pitch and the contact mask (position, pair).

    Pair j is at rho = AB + s + j sigma, in contact while rho <= AD.
    """
    s = (np.arange(n) + 0.5) / n * SIGMA
    rho = AB + s[:, None] + SIGMA * np.arange(int(np.ceil(EPS)))[None, :]
    in_contact = rho <= AD
    k = pair_stiffness(GEAR, PINION, np.where(in_contact, rho, AD), AE)
    return np.sum(np.where(in_contact, k, 0.0), axis=1), in_contact


def test_mean_mesh_stiffness_against_iso_6336():
    k_mesh, in_contact = _mesh_stiffness_over_one_period()
    # Double contact over the first (eps - 1) base pitch of the period.
    assert np.mean(in_contact.sum(axis=1) == 2) == pytest.approx(EPS - 1.0, abs=2e-3)
    mean = k_mesh.mean()
    # Same mean from the pair stiffness integrated along the path, divided by the base pitch.
    rho = np.linspace(AB, AD, 2001)
    assert np.trapezoid(pair_stiffness(GEAR, PINION, rho, AE), rho) / SIGMA == pytest.approx(
        mean, rel=1e-3
    )
    iso = iso6336_mesh_stiffness(48, 70, FACE, EPS)
    ratio = mean / iso["mean"]
    print(
        f"\nmesh stiffness 70/48, m 2 mm, b 20 mm, bore 20 mm: eps_alpha = {EPS:.4f}\n"
        f"  potential energy: mean {mean:.4e} N/m (min {k_mesh.min():.4e}, "
        f"max {k_mesh.max():.4e})\n"
        f"  ISO 6336-1:       mean {iso['mean']:.4e} N/m (c' {iso['c_prime'] / N_PER_MM_UM:.2f}, "
        f"c_gamma_alpha {iso['c_gamma_alpha'] / N_PER_MM_UM:.2f} N/(mm um))\n"
        f"  ratio PEM / ISO = {ratio:.3f}"
    )
    for name, wheel, radius in (("gear z70", GEAR, R_G), ("pinion z48", PINION, R_P)):
        terms = tooth_compliances(**wheel, contact_radius=np.array([radius]))
        print(
            f"  {name} at pitch point [m/N]: "
            + ", ".join(f"{key} {value[0]:.4e}" for key, value in terms.items())
        )
    print(f"  hertz [m/N]: {hertz_compliance(E, NU, FACE):.4e}")
    assert 0.45 <= ratio <= 1.2
    assert k_mesh.max() > k_mesh.min() * 1.3  # double contact visibly stiffer than single


def test_iso_6336_reproduces_reference_values():
    iso = iso6336_mesh_stiffness(48, 70, FACE, EPS)
    assert iso["c_prime"] / N_PER_MM_UM == pytest.approx(14.4, rel=0.02)
    assert iso["c_gamma_alpha"] / N_PER_MM_UM == pytest.approx(22.8, rel=0.02)
    assert iso["mean"] == pytest.approx(4.6e8, rel=0.02)
    assert iso["q_prime"] == pytest.approx(1 / (iso["c_prime"] / (0.8 * 0.975)), rel=1e-12)
    # ISO's z_n1 is the pinion whatever the argument order.
    assert iso6336_mesh_stiffness(70, 48, FACE, EPS) == iso
