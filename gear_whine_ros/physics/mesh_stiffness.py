"""Mesh stiffness K_m(theta_g) over one mesh period, as a cubic spline table (paper 2.2).

The paper tabulates K_m from a FE contact analysis over one mesh period and
interpolates it cubically with theta_g as breakpoints. Here the table comes either
from the analytical potential energy method (``tooth_stiffness.pair_stiffness``
summed over the pairs in contact) or from a user CSV (e.g. their own FE run).

Representation: a piecewise cubic over the mesh angle phi = mod(theta_g, 2 pi / z_g)
with phi = 0 where a pair enters contact (see ``geometry``).

* Analytical: one not-a-knot cubic spline per contact zone, with a break where the
  number of pairs in contact changes. K_m truly jumps there; a spline through the jump
  would ring. Within a zone it is smooth, which keeps the integrator at 4th order.
* CSV: a periodic cubic spline through the user's points, as the paper does.

The kernel evaluates the cubic of the segment containing phi, clamped to the
segments of the contact zone it has frozen for the current substep, so a stage
point a rounding error past a break extends the zone's own polynomial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from gear_whine_ros.core.errors import InputFileError, read_text_file
from gear_whine_ros.physics.geometry import GearGeometry
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.tooth_stiffness import pair_stiffness


@dataclass(frozen=True)
class MeshStiffness:
    """K_m(phi) as a piecewise cubic: breakpoints [rad], coefficients, zone segment ranges."""

    breakpoints: np.ndarray  # (n + 1,) increasing, from 0 to the mesh angle
    coefficients: np.ndarray  # (n, 4): c0 + c1 u + c2 u^2 + c3 u^3, u = phi - breakpoints[i]
    zone_segments: np.ndarray  # (2, 2) int: first and last segment usable in zone 0 and 1
    mesh_angle: float
    source: str
    periodic: bool = False  # True: one C2 spline over the whole period, starting at breakpoints[0]

    def __call__(self, theta_gear: np.ndarray | float) -> np.ndarray:
        """K_m [N/m] at gear angle(s) theta_g [rad] (numpy, for analysis and tests)."""
        start = self.breakpoints[0]
        phi = start + np.mod(np.asarray(theta_gear, dtype=float) - start, self.mesh_angle)
        i = np.clip(np.searchsorted(self.breakpoints, phi, side="right") - 1, 0,
                    len(self.coefficients) - 1)
        u = phi - self.breakpoints[i]
        c = self.coefficients[i]
        return c[..., 0] + u * (c[..., 1] + u * (c[..., 2] + u * c[..., 3]))

    @property
    def mean(self) -> float:
        """Mean over one mesh period [N/m] (exact integral of the cubics)."""
        h = np.diff(self.breakpoints)
        c = self.coefficients
        integral = np.sum(c[:, 0] * h + c[:, 1] * h**2 / 2 + c[:, 2] * h**3 / 3
                          + c[:, 3] * h**4 / 4)
        return float(integral / self.mesh_angle)

    def table(self, points: int = 720) -> tuple[np.ndarray, np.ndarray]:
        """(theta_g, K_m) sampled over one mesh period, e.g. to write a CSV."""
        theta = np.linspace(0.0, self.mesh_angle, points, endpoint=False)
        return theta, self(theta)


def _coefficients(spline: CubicSpline) -> np.ndarray:
    # scipy stores c[k, i] for (x - x_i)^(3 - k); reorder to ascending powers per segment.
    return spline.c[::-1].T.copy()


def analytical_mesh_stiffness(p: RigParameters, g: GearGeometry) -> MeshStiffness:
    """K_m from the potential energy method, one spline per contact zone."""
    common = {
        "module": p.module,
        "pressure_angle": p.pressure_angle,
        "face_width": p.face_width,
        "youngs_modulus": p.youngs_modulus,
        "poisson_ratio": p.poisson_ratio,
        "addendum_coefficient": p.addendum_coefficient,
        "dedendum_coefficient": p.dedendum_coefficient,
    }
    gear = {**common, "teeth": p.teeth_gear, "bore_radius": p.bore_diameter_gear / 2}
    pinion = {**common, "teeth": p.teeth_pinion, "bore_radius": p.bore_diameter_pinion / 2}

    def k_pair(xi: np.ndarray) -> np.ndarray:
        rho_g, _ = g.moment_arms(xi)
        return pair_stiffness(gear, pinion, rho_g, g.ae)

    n = p.stiffness_points_per_zone
    phi_single = g.single_start_angle
    phi_double = np.linspace(0.0, phi_single, n)
    phi_one = np.linspace(phi_single, g.mesh_angle, n)
    xi_double = g.base_radius_gear * phi_double / g.base_pitch
    xi_one = g.base_radius_gear * phi_one / g.base_pitch
    spline_0 = CubicSpline(phi_double, k_pair(xi_double) + k_pair(xi_double + 1.0))
    spline_1 = CubicSpline(phi_one, k_pair(xi_one))
    breakpoints = np.concatenate([phi_double, phi_one[1:]])
    coefficients = np.vstack([_coefficients(spline_0), _coefficients(spline_1)])
    zones = np.array([[0, n - 2], [n - 1, 2 * n - 3]], dtype=np.int64)
    return MeshStiffness(breakpoints, coefficients, zones, g.mesh_angle,
                         "potential energy method (Tian 2004, Sainsot 2004)")


def load_stiffness_csv(path: str | Path, g: GearGeometry) -> MeshStiffness:
    """K_m from a CSV of (theta_g [rad], K_m [N/m]) over one mesh period.

    theta_g is measured from the instant a pair enters contact, as in this package;
    values are wrapped into one mesh period and must be distinct (a last row at the
    period's end, the same point as theta_g = 0, is dropped), and K_m must be positive.
    One header line is allowed. Interpolated by a periodic cubic spline.
    """
    path = Path(path)
    text = read_text_file(path, "stiffness_table")
    rows = []
    header_allowed = True
    for number, line in enumerate(text.splitlines(), start=1):
        cells = [c.strip() for c in line.replace(";", ",").split(",") if c.strip()]
        if not cells or cells[0].startswith("#"):
            continue
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if header_allowed:
                header_allowed = False
                continue  # the header line
            raise InputFileError(f"stiffness_table {path}: line {number} is not numeric") from None
        header_allowed = False
        if len(values) != 2:
            raise InputFileError(
                f"stiffness_table {path}: line {number} has {len(values)} columns, "
                "expected 2 (theta_g [rad], K_m [N/m])"
            )
        rows.append(values)
    data = np.asarray(rows, dtype=float).reshape(-1, 2)
    if len(data) < 8:
        raise InputFileError(f"stiffness_table {path}: needs at least 8 rows, has {len(data)}")
    if not np.all(np.isfinite(data[:, 0])):
        raise InputFileError(f"stiffness_table {path}: theta_g must be finite")
    if not np.all(np.isfinite(data[:, 1])) or np.any(data[:, 1] <= 0.0):
        raise InputFileError(f"stiffness_table {path}: K_m must be finite and > 0 N/m")
    period = g.mesh_angle
    tol = period * 1e-6
    phi = np.mod(data[:, 0], period)
    phi[phi > period - tol] -= period  # the period's end is theta_g = 0 again
    order = np.argsort(phi)
    phi, k = phi[order], data[order, 1]
    if np.any(np.diff(phi) <= tol):
        raise InputFileError(
            f"stiffness_table {path}: theta_g values repeat within one mesh period "
            f"({period:.6g} rad)"
        )
    spline = CubicSpline(np.append(phi, phi[0] + period), np.append(k, k[0]),
                         bc_type="periodic")
    last = len(phi) - 1
    zones = np.array([[0, last], [0, last]], dtype=np.int64)
    return MeshStiffness(spline.x.copy(), _coefficients(spline), zones, period, f"CSV {path}",
                         periodic=True)


def mesh_stiffness(p: RigParameters, g: GearGeometry) -> MeshStiffness:
    """The mesh stiffness the parameters ask for (CSV if given, else analytical)."""
    if p.stiffness_table:
        return load_stiffness_csv(p.stiffness_table, g)
    return analytical_mesh_stiffness(p, g)


def mesh_damping_ratio_to_coefficient(p: RigParameters, g: GearGeometry, k_mean: float) -> float:
    """c_m / k_mean [s]: C_m(t) = (c_m / k_mean) K_m(t), c_m = 2 zeta sqrt(k_mean m_eq).

    m_eq = J_g J_p / (J_g r_bp^2 + J_p r_bg^2) is the equivalent mass of the two gear
    inertias along the line of action (the torsional mesh mode with the bearings rigid).
    """
    m_eq = (p.inertia_gear * p.inertia_pinion) / (
        p.inertia_gear * g.base_radius_pinion**2 + p.inertia_pinion * g.base_radius_gear**2
    )
    c_m = 2.0 * p.mesh_damping_ratio * math.sqrt(k_mean * m_eq)
    return c_m / k_mean
