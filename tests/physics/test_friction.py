"""Sliding friction at the tooth contacts (paper Section 2.4, eqs. 11-16; Xu et al. 2007).

The reference coefficient is the regression of Xu, Kahraman, Anderson & Maddock (2007) as
written in docs/model.md, evaluated here term by term with powers in the units of
the fit (GPa, cP, m/s, m, um), independently of the module's log-sum form.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics import plant as plant_module
from gear_whine_ros.physics.friction import (
    SR_MAX,
    VE_MIN,
    contact_friction,
    friction_coefficient,
    hertz_pressure,
    lubricant_constants,
    xu_friction_coefficient,
)
from gear_whine_ros.physics.geometry import gear_geometry
from gear_whine_ros.physics.load_sharing import load_share
from gear_whine_ros.physics.parameters import RigParameters

# docs/model.md, Xu et al. (2007) coefficient table b1..b9.
B = (-8.916465, 1.03303, 1.036077, -0.354068, 2.812084, -0.100601, 0.752755, -0.390958,
     0.620305)

PARAMS = RigParameters()
GEOMETRY = gear_geometry(PARAMS)
E_STAR = PARAMS.youngs_modulus / (2.0 * (1.0 - PARAMS.poisson_ratio**2))  # Johnson eq. 4.45
LOG10_NU, BASE = lubricant_constants(PARAMS.lubricant_viscosity, PARAMS.surface_roughness)
OMEGA_G = 2.0 * math.pi * 200.0 / 70.0  # gear speed at 200 Hz mesh frequency [rad/s]
OMEGA_P = OMEGA_G * GEOMETRY.base_radius_gear / GEOMETRY.base_radius_pinion
F_N = PARAMS.load_torque / GEOMETRY.base_radius_pinion  # total normal force [N], ~443 N


def xu_reference(sr: float, ph_pa: float, ve: float, nu_pa_s: float, radius: float,
                 roughness: float) -> float:
    """mu = e^f Ph^b2 |SR|^b3 Ve^b6 nu0^b7 R^b8 in the units of the fit."""
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = B
    ph, nu, s = ph_pa * 1e-9, nu_pa_s * 1e3, roughness * 1e6
    x = abs(sr) * ph * math.log10(nu)
    f = b1 + b4 * x + b5 * math.exp(-x) + b9 * math.exp(s)
    return math.exp(f) * ph**b2 * abs(sr) ** b3 * ve**b6 * nu**b7 * radius**b8


def contact_state(xi: float) -> dict[str, float]:
    """Kinematics and load of the pair at xi at the paper's operating point (rigid)."""
    rho_g, rho_p = (float(v) for v in GEOMETRY.moment_arms(xi))
    v_g, v_p = OMEGA_G * rho_g, OMEGA_P * rho_p
    radius = rho_g * rho_p / (rho_g + rho_p)
    load = F_N * load_share(xi, GEOMETRY.contact_ratio)
    ph = math.sqrt(load / PARAMS.face_width * E_STAR / (math.pi * radius))
    return {"rho_g": rho_g, "rho_p": rho_p, "sr": 2 * (v_g - v_p) / (v_g + v_p),
            "ve": 0.5 * (v_g + v_p), "radius": radius, "load": load, "ph": ph,
            "v_s": v_g - v_p}


def mu(sr: float, ph: float = 0.3e9, ve: float = 0.45, radius: float = 0.01) -> float:
    return xu_friction_coefficient(sr, ph, ve, PARAMS.lubricant_viscosity, radius,
                                   PARAMS.surface_roughness)


def friction_at(load: float, rho_g: float, rho_p: float, omega_g: float = OMEGA_G,
                omega_p: float = OMEGA_P, xdot_g: float = 0.0,
                xdot_p: float = 0.0) -> tuple[float, float, float]:
    return contact_friction(load, rho_g, rho_p, omega_g, omega_p, xdot_g, xdot_p,
                            PARAMS.face_width, E_STAR, LOG10_NU, BASE)


def test_hertz_pressure_of_a_line_contact() -> None:
    c = contact_state(GEOMETRY.pitch_xi)  # single contact: the whole load
    assert c["load"] == pytest.approx(F_N, rel=1e-12)
    ph = hertz_pressure(c["load"], c["radius"], PARAMS.face_width, E_STAR)
    assert ph == pytest.approx(c["ph"], rel=1e-12)
    assert ph == pytest.approx(0.286e9, rel=0.01)  # ~0.3 GPa as the module documents
    assert hertz_pressure(0.0, c["radius"], PARAMS.face_width, E_STAR) == 0.0
    assert hertz_pressure(-10.0, c["radius"], PARAMS.face_width, E_STAR) == 0.0


@pytest.mark.parametrize("sr", [-1.5, -0.5, 0.05, 0.3, 1.0, 1.99])
@pytest.mark.parametrize("ph", [0.1e9, 0.3e9, 1.2e9])
def test_coefficient_matches_the_published_fit(sr: float, ph: float) -> None:
    ve, radius = 0.45, 0.012
    expected = xu_reference(sr, ph, ve, PARAMS.lubricant_viscosity, radius,
                            PARAMS.surface_roughness)
    assert mu(sr, ph, ve, radius) == pytest.approx(expected, rel=1e-10)


def test_coefficient_in_plausible_band_near_start_of_contact() -> None:
    for xi in np.linspace(0.0, 0.1, 6):
        c = contact_state(xi)
        assert c["ve"] == pytest.approx(0.45, abs=0.01)
        assert 0.15e9 < c["ph"] < 0.2e9  # a third of the load at the start of contact
        value = mu(c["sr"], c["ph"], c["ve"], c["radius"])
        assert 0.02 <= value <= 0.05, (xi, value)
    assert mu(**{k: contact_state(0.0)[k] for k in ("sr", "ph", "ve", "radius")}) == (
        pytest.approx(0.027, abs=0.001))


def test_coefficient_vanishes_with_sliding() -> None:
    values = [mu(sr) for sr in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6)]
    assert all(a > b for a, b in itertools.pairwise(values))
    assert values[-1] < 1e-7
    # mu ~ |SR|^b3 as SR -> 0 (the exponential terms tend to constants).
    assert values[-2] / values[-1] == pytest.approx(10.0 ** B[2], rel=1e-4)
    assert mu(0.0) == 0.0


def test_slide_roll_clamp() -> None:
    at_limit = mu(SR_MAX)
    assert SR_MAX == 2.0
    for sr in (2.5, 10.0, 1e6, -3.0):
        assert mu(sr) == pytest.approx(at_limit, rel=1e-14)
    assert mu(0.95 * SR_MAX) != pytest.approx(at_limit, rel=1e-3)
    assert mu(-0.7) == pytest.approx(mu(0.7), rel=1e-14)  # the sign of SR is ignored


def test_entraining_velocity_floor() -> None:
    at_floor = mu(0.4, ve=VE_MIN)
    assert VE_MIN == 0.05
    for ve in (0.0, 1e-9, 0.01, -0.02):
        assert mu(0.4, ve=ve) == pytest.approx(at_floor, rel=1e-14)
    assert math.isfinite(mu(0.4, ve=0.0))
    assert mu(0.4, ve=2 * VE_MIN) == pytest.approx(at_floor * 2.0 ** B[5], rel=1e-12)
    assert mu(0.4, ve=-0.3) == pytest.approx(mu(0.4, ve=0.3), rel=1e-14)


def test_no_load_no_friction() -> None:
    rho_g, rho_p = GEOMETRY.ab, GEOMETRY.ae - GEOMETRY.ab
    assert friction_at(0.0, rho_g, rho_p) == (0.0, 0.0, 0.0)
    assert friction_at(-50.0, rho_g, rho_p) == (0.0, 0.0, 0.0)
    assert friction_coefficient(0.5, 0.0, 0.4, 0.01, LOG10_NU, BASE) == 0.0
    # No rolling (both surfaces still): no entraining, no defined SR.
    assert friction_at(100.0, rho_g, rho_p, omega_g=0.0, omega_p=0.0) == (0.0, 0.0, 0.0)


def test_zero_friction_at_the_pitch_point() -> None:
    rho_g, rho_p = GEOMETRY.ac, GEOMETRY.ae - GEOMETRY.ac
    assert rho_g / rho_p == pytest.approx(GEOMETRY.base_radius_gear
                                          / GEOMETRY.base_radius_pinion, rel=1e-12)
    force, coefficient, loss = friction_at(F_N, rho_g, rho_p)
    assert abs(force) < 1e-9
    assert coefficient < 1e-12
    assert loss < 1e-12


def test_friction_reverses_across_the_pitch_point() -> None:
    xi_c = GEOMETRY.pitch_xi
    signs = []
    for xi in (0.0, 0.3, xi_c - 0.05, xi_c - 1e-3, xi_c + 1e-3, xi_c + 0.05, 1.3, 1.77):
        c = contact_state(xi)
        force, _, _ = friction_at(c["load"], c["rho_g"], c["rho_p"])
        assert np.sign(force) == np.sign(c["v_s"])  # eq. 11: F_fg = sgn(V_s) mu F_N
        signs.append(np.sign(force))
    assert signs == [-1, -1, -1, -1, 1, 1, 1, 1]  # the gear flank is slower before C


@pytest.mark.parametrize("xi", [0.0, 0.2, 0.6, 1.0, 1.5, 1.77])
@pytest.mark.parametrize("xdot", [(0.0, 0.0), (0.03, -0.01), (-0.05, 0.02)])
def test_power_loss_is_mu_times_load_times_sliding_speed(xi: float, xdot: tuple) -> None:
    c = contact_state(xi)
    xdot_g, xdot_p = xdot
    force, coefficient, loss = friction_at(c["load"], c["rho_g"], c["rho_p"],
                                           xdot_g=xdot_g, xdot_p=xdot_p)
    v_g = OMEGA_G * c["rho_g"] - xdot_g  # eq. 13
    v_p = OMEGA_P * c["rho_p"] - xdot_p
    v_s, v_r = v_g - v_p, v_g + v_p
    ph = math.sqrt(c["load"] / PARAMS.face_width * E_STAR / (math.pi * c["radius"]))
    expected_mu = xu_reference(2 * v_s / v_r, ph, 0.5 * v_r, PARAMS.lubricant_viscosity,
                               c["radius"], PARAMS.surface_roughness)
    assert coefficient == pytest.approx(expected_mu, rel=1e-10)
    assert force == pytest.approx(math.copysign(expected_mu * c["load"], v_s), rel=1e-10)
    assert loss >= 0.0
    assert loss == pytest.approx(coefficient * c["load"] * abs(v_s), rel=1e-12)
    # The friction on the two flanks does power -F_fg V_s = -mu F |V_s|: it only dissipates.
    assert -force * v_s == pytest.approx(-loss, rel=1e-12)


# --- in the kernel ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def mesh_columns() -> dict[str, np.ndarray]:
    plant = plant_module.Plant(RigParameters(friction="xu"))
    rows = plant.run(np.full(300, plant.static_drive_torque))  # 6 mesh periods
    mesh = rows[:, plant_module.MESH]
    return {name: mesh[:, i] for i, name in enumerate(MESH_FIELDS)}


def test_kernel_friction_reverses_at_the_pitch_point(mesh_columns) -> None:
    xi = mesh_columns["contact_position"]
    f_fg = mesh_columns["friction_force_gear"]
    single = xi >= GEOMETRY.contact_ratio - 1.0
    xi_c = GEOMETRY.pitch_xi
    # In single contact the friction force has the sign of xi - xi_C (before C the gear's
    # flank is the slower one).
    np.testing.assert_array_equal(np.sign(f_fg[single]), np.sign(xi[single] - xi_c))
    crossings = 0
    for k in range(len(xi) - 1):
        if single[k] and single[k + 1] and xi[k] < xi_c <= xi[k + 1]:
            crossings += 1
            assert f_fg[k] < 0.0 < f_fg[k + 1]
            zero = xi[k] - f_fg[k] * (xi[k + 1] - xi[k]) / (f_fg[k + 1] - f_fg[k])
            assert zero == pytest.approx(xi_c, abs=5e-3)  # measured within 1e-3
    assert crossings >= 5


def test_kernel_friction_forces_and_moments(mesh_columns) -> None:
    xi = mesh_columns["contact_position"]
    f_fg = mesh_columns["friction_force_gear"]
    assert np.max(np.abs(f_fg)) > 1.0  # friction is on: a few newtons
    np.testing.assert_array_equal(mesh_columns["friction_force_pinion"], -f_fg)  # eq. 11
    assert np.all(mesh_columns["friction_power_loss"] >= 0.0)
    assert np.all(mesh_columns["friction_power_loss_mean"] >= 0.0)
    single = xi >= GEOMETRY.contact_ratio - 1.0
    assert np.sum(single) >= 50
    rho_g = GEOMETRY.ab + xi[single] * GEOMETRY.base_pitch  # eq. 14
    np.testing.assert_allclose(mesh_columns["friction_moment_gear"][single],
                               f_fg[single] * rho_g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mesh_columns["friction_moment_pinion"][single],
                               -f_fg[single] * (GEOMETRY.ae - rho_g), rtol=1e-9, atol=1e-12)


def test_double_contact_friction_sums_the_two_pairs_about_each_axis() -> None:
    """In double contact (eq. 16) each pair carries its share of F_N (eq. 10) with its own
    arms: the newer pair at rho_g = AB + xi p_b, the older one a base pitch further. The
    kernel's F_fg, M_fg and M_fp are the sums of contact_friction over the two pairs,
    recomputed here from the state's speeds, to 1e-9."""
    plant = plant_module.Plant(PARAMS)
    diag = np.zeros(kn.N_STATE)
    checked = 0
    for _ in range(200):
        plant.step_row(plant.static_drive_torque)
        if plant._zone() != 0:  # single contact
            continue
        y = plant.state
        kn.diagnostics(y, plant.p, plant.kx, plant.kc, plant.kz, diag)
        rho_new = GEOMETRY.ab + diag[kn.D_XI] * GEOMETRY.base_pitch
        force, moment_g, moment_p = 0.0, 0.0, 0.0
        for share, rho_g in ((diag[kn.D_FN2], rho_new),
                             (diag[kn.D_FN1], rho_new + GEOMETRY.base_pitch)):
            rho_p = GEOMETRY.ae - rho_g
            f, _, _ = contact_friction(share, rho_g, rho_p, y[9], y[10], y[12], y[14],
                                       PARAMS.face_width, plant.p[kn.E_STAR],
                                       plant.p[kn.LOG10_NU], plant.p[kn.MU_BASE])
            force, moment_g, moment_p = force + f, moment_g + f * rho_g, moment_p - f * rho_p
        assert diag[kn.D_FN1] > 0 and diag[kn.D_FN2] > 0
        np.testing.assert_allclose([diag[kn.D_FFG], diag[kn.D_MFG], diag[kn.D_MFP]],
                                   [force, moment_g, moment_p], rtol=1e-9, atol=1e-12)
        checked += 1
    assert checked >= 50


def test_kernel_power_loss_matches_the_mean_over_the_run(mesh_columns) -> None:
    # The period mean and the instantaneous samples describe the same dissipation.
    inst = mesh_columns["friction_power_loss"][50:]
    mean = mesh_columns["friction_power_loss_mean"][50:]
    assert np.mean(mean) == pytest.approx(np.mean(inst), rel=0.05)
    assert 0.5 < np.mean(mean) < 2.0  # ~1 W at the paper's operating point
