"""Geometry of the paper's spur pair along the line of action (paper eqs. 14-15, Fig. 4).

The reference values are computed here from the textbook formulas (Niemann, ISO 21771),
not from the module: base radii r_b = r cos(alpha), base pitch pi m cos(alpha), and the
transverse contact ratio from the tip circles and the centre distance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.physics.geometry import DOUBLE_CONTACT, SINGLE_CONTACT, gear_geometry
from gear_whine_ros.physics.parameters import RigParameters

# The pair of the paper, Section 2.2: 70-tooth driving gear, 48-tooth pinion, module
# 2 mm, 20 deg, standard addendum of one module.
Z_G, Z_P = 70, 48
M = 2e-3  # [m]
ALPHA = math.radians(20.0)
ADDENDUM = 1.0 * M  # [m]


def contact_ratio(z_g: int, z_p: int, m: float, alpha: float, addendum: float) -> float:
    """Transverse contact ratio from the tip circles and the centre distance (textbook)."""
    r_g, r_p = z_g * m / 2, z_p * m / 2
    centre_distance = r_g + r_p
    path = (math.sqrt((r_g + addendum) ** 2 - (r_g * math.cos(alpha)) ** 2)
            + math.sqrt((r_p + addendum) ** 2 - (r_p * math.cos(alpha)) ** 2)
            - centre_distance * math.sin(alpha))
    return path / (math.pi * m * math.cos(alpha))


R_G, R_P = Z_G * M / 2, Z_P * M / 2
R_BG, R_BP = R_G * math.cos(ALPHA), R_P * math.cos(ALPHA)
SIGMA = math.pi * M * math.cos(ALPHA)
AE = (R_P + R_G) * math.sin(ALPHA)  # eq. 15
AB = AE - math.sqrt((R_P + ADDENDUM) ** 2 - R_BP**2)  # eq. 15
AD = math.sqrt((R_G + ADDENDUM) ** 2 - R_BG**2)  # the gear's tip ends contact
EPS = contact_ratio(Z_G, Z_P, M, ALPHA, ADDENDUM)


@pytest.fixture(scope="module")
def geometry():
    return gear_geometry(RigParameters())


def test_radii_and_base_pitch(geometry) -> None:
    assert geometry.pitch_radius_gear == pytest.approx(0.070, rel=1e-12)
    assert geometry.pitch_radius_pinion == pytest.approx(0.048, rel=1e-12)
    assert geometry.base_radius_gear == pytest.approx(R_BG, rel=1e-12)
    assert geometry.base_radius_pinion == pytest.approx(R_BP, rel=1e-12)
    assert geometry.base_radius_gear == pytest.approx(0.0657785, abs=1e-7)
    assert geometry.base_radius_pinion == pytest.approx(0.0451052, abs=1e-7)
    assert geometry.tip_radius_gear == pytest.approx(0.072, rel=1e-12)
    assert geometry.tip_radius_pinion == pytest.approx(0.050, rel=1e-12)
    assert geometry.root_radius_gear == pytest.approx(0.070 - 1.25 * M, rel=1e-12)
    assert geometry.base_pitch == pytest.approx(SIGMA, rel=1e-12)
    assert geometry.base_pitch == pytest.approx(5.90426e-3, abs=1e-8)
    # One mesh period turns the gear's base circle by exactly one base pitch.
    assert geometry.mesh_angle == pytest.approx(2 * math.pi / Z_G, rel=1e-12)
    assert geometry.base_radius_gear * geometry.mesh_angle == pytest.approx(SIGMA, rel=1e-12)


def test_line_of_action_points(geometry) -> None:
    assert geometry.ae == pytest.approx(AE, rel=1e-12)
    assert geometry.ab == pytest.approx(AB, rel=1e-12)
    assert geometry.ad == pytest.approx(AD, rel=1e-12)
    assert geometry.ae == pytest.approx(0.0403584, abs=1e-7)
    assert geometry.ab == pytest.approx(0.0187825, abs=1e-7)
    assert geometry.ad == pytest.approx(0.0292778, abs=1e-7)
    assert 0.0 < geometry.ab < geometry.ac < geometry.ad < geometry.ae


def test_contact_ratio(geometry) -> None:
    assert abs(EPS - 1.7776) < 5e-5
    assert geometry.contact_ratio == pytest.approx(EPS, rel=1e-12)
    assert (geometry.ad - geometry.ab) / geometry.base_pitch == pytest.approx(EPS, rel=1e-12)


def test_pitch_point(geometry) -> None:
    # C divides AE in the ratio of the base radii (rho_g / rho_p = r_bg / r_bp).
    ac = AE * R_BG / (R_BG + R_BP)
    assert geometry.ac == pytest.approx(ac, rel=1e-12)
    assert geometry.ac == pytest.approx(R_G * math.sin(ALPHA), rel=1e-12)
    xi_c = (ac - AB) / SIGMA
    assert geometry.pitch_xi == pytest.approx(xi_c, rel=1e-12)
    assert geometry.pitch_xi == pytest.approx(0.87375, abs=1e-5)
    # The pitch point lies in the single-contact zone of this pair.
    assert EPS - 1.0 < geometry.pitch_xi < 1.0


def test_mesh_position_is_travel_of_the_newest_pair(geometry) -> None:
    period = geometry.mesh_angle
    for fraction in (0.0, 0.1, 0.5, 0.77, 0.9, 0.999):
        for turns in (0, 1, 7, -3):
            theta = (turns + fraction) * period
            s = float(geometry.mesh_position(theta))
            assert s == pytest.approx(fraction * SIGMA, abs=1e-12)
    thetas = np.linspace(-2.0, 2.0, 1001)
    s = geometry.mesh_position(thetas)
    assert np.all((s >= 0.0) & (s < SIGMA))


def test_pairs_in_contact_double_and_single(geometry) -> None:
    period = geometry.mesh_angle
    pairs = geometry.pairs_in_contact(0.3 * period)
    assert len(pairs) == 2
    assert pairs[0] == pytest.approx(0.3, abs=1e-12)
    assert pairs[1] == pytest.approx(1.3, abs=1e-12)
    pairs = geometry.pairs_in_contact(0.9 * period + 5 * period)
    assert len(pairs) == 1
    assert pairs[0] == pytest.approx(0.9, abs=1e-12)


def test_zone_boundaries(geometry) -> None:
    start = geometry.single_start
    assert start == pytest.approx((EPS - 1.0) * SIGMA, rel=1e-12)
    # A new pair enters at s = 0: double contact, the older pair at xi = 1.
    assert geometry.zone_of(0.0) == DOUBLE_CONTACT
    assert geometry.pairs_in_contact(0.0) == [0.0, 1.0]
    # The older pair leaves at s = (eps - 1) sigma: single contact from there on.
    assert geometry.zone_of(start) == SINGLE_CONTACT
    assert geometry.zone_of(np.nextafter(start, 0.0)) == DOUBLE_CONTACT
    assert geometry.zone_of(np.nextafter(SIGMA, 0.0)) == SINGLE_CONTACT
    r_bg = geometry.base_radius_gear
    assert len(geometry.pairs_in_contact((start - 1e-12) / r_bg)) == 2
    assert len(geometry.pairs_in_contact((start + 1e-12) / r_bg)) == 1
    # Over a period, two pairs are in contact for the fraction eps - 1 of the time.
    thetas = (np.arange(20000) + 0.5) / 20000 * geometry.mesh_angle
    counts = np.array([len(geometry.pairs_in_contact(t)) for t in thetas])
    assert set(counts.tolist()) == {1, 2}
    assert np.mean(counts == 2) == pytest.approx(EPS - 1.0, abs=1e-4)
    xi_all = np.concatenate([geometry.pairs_in_contact(t) for t in thetas])
    assert xi_all.min() >= 0.0
    assert xi_all.max() <= EPS


def test_moment_arms_sum_to_ae(geometry) -> None:
    xi = np.linspace(-0.5, 2.5, 301)  # also outside contact: eq. 14 is linear in xi
    rho_g, rho_p = geometry.moment_arms(xi)
    np.testing.assert_allclose(rho_g + rho_p, AE, rtol=1e-12)
    np.testing.assert_allclose(rho_g, AB + xi * SIGMA, rtol=1e-12)
    # At B, C and D the arms are the distances AB, AC and AD.
    rho_g, rho_p = geometry.moment_arms(np.array([0.0, geometry.pitch_xi, EPS]))
    np.testing.assert_allclose(rho_g, [AB, R_G * math.sin(ALPHA), AD], rtol=1e-12)
    np.testing.assert_allclose(rho_p, [AE - AB, R_P * math.sin(ALPHA), AE - AD], rtol=1e-12)


def test_moment_arms_are_involute_radii_of_curvature(geometry) -> None:
    xi = np.linspace(0.0, EPS, 57)
    r_gear, r_pinion = geometry.contact_radii(xi)
    rho_g, rho_p = geometry.moment_arms(xi)
    # Radius of curvature of an involute at radius r: sqrt(r^2 - r_b^2).
    np.testing.assert_allclose(np.sqrt(r_gear**2 - R_BG**2), rho_g, rtol=1e-10)
    np.testing.assert_allclose(np.sqrt(r_pinion**2 - R_BP**2), rho_p, rtol=1e-10)
    # Contact starts at the pinion's tip and ends at the gear's tip; at C both run on
    # their pitch circles.
    r_g_c, r_p_c = geometry.contact_radii(np.array([0.0, geometry.pitch_xi, EPS]))
    assert r_p_c[0] == pytest.approx(R_P + ADDENDUM, rel=1e-12)
    assert r_g_c[2] == pytest.approx(R_G + ADDENDUM, rel=1e-12)
    assert r_g_c[1] == pytest.approx(R_G, rel=1e-12)
    assert r_p_c[1] == pytest.approx(R_P, rel=1e-12)
    # Every contact lies between the base circle and the tip of each gear.
    assert np.all((r_gear >= R_BG) & (r_gear <= R_G + ADDENDUM + 1e-15))
    assert np.all((r_pinion >= R_BP) & (r_pinion <= R_P + ADDENDUM + 1e-15))


@pytest.mark.parametrize(
    "changes",
    [
        # Contact ratio <= 1: short teeth on small gears.
        {"teeth_gear": 12, "teeth_pinion": 12, "addendum_coefficient": 0.5},
        {"addendum_coefficient": 0.5},  # the paper's pair with half-height teeth
        # Contact ratio >= 2: low pressure angle and many teeth, inside the allowed ranges.
        {"teeth_gear": 50, "teeth_pinion": 50, "pressure_angle_deg": 15.0},
        {"pressure_angle_deg": 15.0},  # the paper's pair at 15 deg
        {"teeth_gear": 100, "teeth_pinion": 100, "pressure_angle_deg": 10.0},
    ],
)
def test_contact_ratio_outside_one_to_two_is_refused(changes: dict) -> None:
    params = RigParameters().replace(**changes)  # every value is inside its own range
    eps = contact_ratio(params.teeth_gear, params.teeth_pinion, params.module,
                        params.pressure_angle, params.addendum_coefficient * params.module)
    assert not 1.0 < eps < 2.0
    with pytest.raises(ParameterError, match=r"contact ratio") as info:
        gear_geometry(params)
    message = str(info.value)
    assert "(1, 2)" in message
    assert f"{eps:.3f}" in message


def test_contact_ratio_just_above_one_is_accepted() -> None:
    params = RigParameters(addendum_coefficient=0.55)
    eps = contact_ratio(Z_G, Z_P, M, ALPHA, 0.55 * M)
    assert eps == pytest.approx(1.0212, abs=1e-4)
    assert gear_geometry(params).contact_ratio == pytest.approx(eps, rel=1e-12)


def test_interference_is_refused() -> None:
    # A 12-tooth pinion at 10 deg: the gear's tip passes the pinion's tangent point E.
    with pytest.raises(ParameterError, match="interference"):
        gear_geometry(RigParameters(teeth_gear=50, teeth_pinion=12, pressure_angle_deg=10.0))


def test_bore_outside_the_root_circle_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"'bore_diameter_gear' = 0.2 m .* \(0, 0.135\) m"):
        gear_geometry(RigParameters(bore_diameter_gear=0.2))
    with pytest.raises(ParameterError, match="'bore_diameter_pinion'"):
        gear_geometry(RigParameters(bore_diameter_pinion=0.0911))
