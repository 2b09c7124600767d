"""Mesh stiffness K_m(theta_g) over one mesh period (paper Section 2.2): table and CSV."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.physics import plant as plant_module
from gear_whine_ros.physics.geometry import gear_geometry
from gear_whine_ros.physics.mesh_stiffness import (
    analytical_mesh_stiffness,
    load_stiffness_csv,
    mesh_damping_ratio_to_coefficient,
)
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.tooth_stiffness import pair_stiffness

PARAMS = RigParameters()
GEOMETRY = gear_geometry(PARAMS)
PERIOD = GEOMETRY.mesh_angle
PHI_SINGLE = GEOMETRY.single_start / GEOMETRY.base_radius_gear  # single contact starts


def pair_k(xi: np.ndarray) -> np.ndarray:
    """Stiffness of one pair at xi, straight from the potential energy method."""
    common = {"module": PARAMS.module, "pressure_angle": PARAMS.pressure_angle,
              "face_width": PARAMS.face_width, "youngs_modulus": PARAMS.youngs_modulus,
              "poisson_ratio": PARAMS.poisson_ratio}
    gear = {**common, "teeth": PARAMS.teeth_gear, "bore_radius": PARAMS.bore_diameter_gear / 2}
    pinion = {**common, "teeth": PARAMS.teeth_pinion,
              "bore_radius": PARAMS.bore_diameter_pinion / 2}
    rho_g = GEOMETRY.ab + np.asarray(xi, dtype=float) * GEOMETRY.base_pitch
    return pair_stiffness(gear, pinion, rho_g, GEOMETRY.ae)


@pytest.fixture(scope="module")
def table():
    return analytical_mesh_stiffness(PARAMS, GEOMETRY)


@pytest.fixture(scope="module")
def csv_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("stiffness") / "k_m.csv"
    assert cli_main(["stiffness", "--out", str(path)]) == 0
    return path


def test_table_is_positive_and_of_the_expected_size(table) -> None:
    _, k = table.table(2000)
    assert np.all(k > 0.0)
    # The potential energy method with the fillet term: ~0.53 of the ISO 6336 estimate
    # (4.6e8 N/m) for this pair, as docs/model.md anticipates (~0.56).
    assert 2.0e8 < table.mean < 3.0e8


def test_table_jumps_where_the_number_of_pairs_changes(table) -> None:
    eps = GEOMETRY.contact_ratio
    tiny = 1e-12
    # The older pair leaves at xi = eps: K drops by its stiffness there.
    before, after = table(PHI_SINGLE - tiny), table(PHI_SINGLE + tiny)
    assert before > 1.5 * after
    assert before - after == pytest.approx(float(pair_k(eps)), rel=1e-6)
    # A new pair enters at xi = 0: K rises by its stiffness.
    before, after = table(PERIOD - tiny), table(tiny)
    assert after > 1.5 * before
    assert after - before == pytest.approx(float(pair_k(0.0)), rel=1e-6)
    # Within a zone K is continuous: no jump anywhere else.
    theta = np.linspace(0.0, PERIOD, 4001)[:-1]
    steps = np.abs(np.diff(table(theta)))
    big = theta[1:][steps > 0.2 * table.mean]
    assert len(big) == 1
    assert big[0] == pytest.approx(PHI_SINGLE, abs=PERIOD / 4000)


def test_table_values_are_the_sum_over_pairs_in_contact(table) -> None:
    theta = (np.arange(997) + 0.5) / 997 * PERIOD
    xi = GEOMETRY.mesh_position(theta) / GEOMETRY.base_pitch
    double = xi < GEOMETRY.contact_ratio - 1.0
    direct = pair_k(xi) + np.where(double, pair_k(np.where(double, xi + 1.0, 1.0)), 0.0)
    np.testing.assert_allclose(table(theta), direct, rtol=1e-4)  # 64-knot splines per zone


def test_mean_agrees_with_a_direct_average(table) -> None:
    n = 20000
    theta = (np.arange(n) + 0.5) / n * PERIOD
    pairs = [GEOMETRY.pairs_in_contact(t) for t in theta]
    width = np.array([len(p) for p in pairs])
    xi = np.array([p[0] for p in pairs])
    older = np.array([p[-1] for p in pairs])  # equals xi in single contact
    total = pair_k(xi) + np.where(width == 2, pair_k(older), 0.0)
    assert table.mean == pytest.approx(np.mean(total), rel=5e-3)
    # The exact integral of the cubics against the midpoint rule on the table itself
    # (which errs by ~jump * h / period at the jump inside a grid cell).
    assert table.mean == pytest.approx(np.mean(table(theta)), rel=5e-5)


def test_table_is_periodic(table) -> None:
    rng = np.random.default_rng(7)
    theta = rng.uniform(0.0, PERIOD, 300)
    theta = theta[(np.abs(theta - PHI_SINGLE) > 1e-9) & (theta > 1e-9)
                  & (theta < PERIOD - 1e-9)]
    for turns in (1, 5, -3, 70):
        np.testing.assert_allclose(table(theta + turns * PERIOD), table(theta), rtol=1e-9)


# --- CSV --------------------------------------------------------------------------------


def test_csv_round_trip(csv_path: Path, table) -> None:
    text = csv_path.read_text()
    assert text.startswith("#")  # a header line is allowed
    data = np.loadtxt(csv_path, delimiter=",")
    assert data.shape == (720, 2)
    np.testing.assert_allclose(data[:, 1], table(data[:, 0]), rtol=1e-11)
    loaded = load_stiffness_csv(csv_path, GEOMETRY)
    assert loaded.periodic
    assert str(csv_path) in loaded.source
    np.testing.assert_allclose(loaded(data[:, 0]), data[:, 1], rtol=1e-9)
    np.testing.assert_allclose(loaded(data[:, 0] + 3 * PERIOD), data[:, 1], rtol=1e-9)
    assert loaded.mean == pytest.approx(table.mean, rel=0.01)


def test_plant_runs_on_a_csv_table(csv_path: Path) -> None:
    params = RigParameters(stiffness_table=str(csv_path), friction="none")
    plant = plant_module.Plant(params)
    assert plant.stiffness.periodic
    rows = plant.run(np.full(500, plant.static_drive_torque))  # 10 mesh periods
    mesh = rows[:, plant_module.MESH]
    f_n = mesh[:, MESH_FIELDS.index("normal_force")]
    expected = params.load_torque / plant.geometry.base_radius_pinion  # ~443 N
    assert np.mean(f_n) == pytest.approx(expected, rel=0.02)
    k_m = mesh[:, MESH_FIELDS.index("mesh_stiffness")]
    assert np.all(k_m > 0.0)
    assert np.mean(k_m) == pytest.approx(plant.stiffness.mean, rel=0.05)


def _write(tmp_path: Path, name: str, lines: list[str]) -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _rows(n: int = 12, k: float = 2.5e8) -> list[str]:
    return [f"{i * PERIOD / n!r},{k!r}" for i in range(n)]


def _expect_error(path: Path, match: str) -> None:
    with pytest.raises(InputFileError, match=match) as info:
        load_stiffness_csv(path, GEOMETRY)
    assert str(path) in str(info.value)


def test_csv_missing_file(tmp_path: Path) -> None:
    _expect_error(tmp_path / "nope.csv", "cannot read")


def test_csv_unreadable_directory(tmp_path: Path) -> None:
    _expect_error(tmp_path, "cannot read")


def test_csv_wrong_column_count(tmp_path: Path) -> None:
    rows = _rows()
    rows[4] = f"{rows[4]},1.0"
    _expect_error(_write(tmp_path, "three.csv", rows), "line 5 has 3 columns, expected 2")
    rows = _rows()
    rows[2] = "0.01"
    _expect_error(_write(tmp_path, "one.csv", rows), "line 3 has 1 columns")


def test_csv_non_numeric_line(tmp_path: Path) -> None:
    rows = _rows()
    rows[6] = "0.05,abc"
    _expect_error(_write(tmp_path, "text.csv", ["theta, K", *rows]), "line 8 is not numeric")


@pytest.mark.parametrize("bad", [0.0, -1e8, float("nan"), float("inf")])
def test_csv_non_positive_or_non_finite_stiffness(tmp_path: Path, bad: float) -> None:
    rows = _rows()
    rows[3] = f"{3 * PERIOD / 12!r},{bad!r}"
    _expect_error(_write(tmp_path, "bad.csv", rows), "K_m must be finite and > 0")


def test_csv_too_few_rows(tmp_path: Path) -> None:
    _expect_error(_write(tmp_path, "short.csv", _rows(7)), "at least 8 rows, has 7")
    _expect_error(_write(tmp_path, "empty.csv", ["# nothing"]), "at least 8 rows, has 0")


def test_csv_repeated_theta(tmp_path: Path) -> None:
    rows = _rows()
    _expect_error(_write(tmp_path, "repeat.csv", [*rows, rows[5]]), "repeat")
    # theta and theta + one mesh period are the same point of the period.
    wrapped = f"{5 * PERIOD / 12 + PERIOD!r},2.4e8"
    _expect_error(_write(tmp_path, "wrap.csv", [*rows, wrapped]), "repeat")


def test_csv_binary_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.csv"
    path.write_bytes(b"\xff\xfe\x00\x81 not a csv \x80\x9f")
    _expect_error(path, "stiffness_table")


def test_csv_with_both_ends_of_the_period(tmp_path: Path, table) -> None:
    theta = np.linspace(0.0, PERIOD, 361)
    theta[-1] = PERIOD * (1.0 - 1e-12)  # an FE export that includes the end of the period
    lines = [f"{t!r},{k!r}" for t, k in zip(theta.tolist(), table(theta).tolist(), strict=True)]
    path = _write(tmp_path, "closed.csv", lines)
    try:
        loaded = load_stiffness_csv(path, GEOMETRY)
    except InputFileError as exc:  # refusing the table is a correct answer
        assert str(path) in str(exc)
        return
    # ... and so is merging the duplicate point: then the spline must stay physical.
    probe = np.linspace(0.0, PERIOD, 5001)
    values = loaded(probe)
    assert np.all(values > 0.0)
    assert np.max(values) < 2.0 * np.max(table(probe))


def test_damping_coefficient_by_hand() -> None:
    k_mean = 2.5e8  # [N/m]
    # Gear inertias reflected onto the line of action, in series (J / r_b^2, kg).
    m_gear = 5.88e-3 / 0.0657784834550136**2  # 1.3590 kg
    m_pinion = 1.30e-3 / 0.045105245797723605**2  # 0.63898 kg
    m_eq = 1.0 / (1.0 / m_gear + 1.0 / m_pinion)  # 0.43462 kg
    assert m_eq == pytest.approx(0.43462, rel=1e-4)
    c_m = 2.0 * 0.07 * math.sqrt(k_mean * m_eq)  # [N s/m], ~1459
    assert c_m == pytest.approx(1459.3, rel=1e-3)
    ratio = mesh_damping_ratio_to_coefficient(PARAMS, GEOMETRY, k_mean)
    assert ratio == pytest.approx(c_m / k_mean, rel=1e-12)
    assert ratio == pytest.approx(5.837e-6, rel=1e-3)  # [s]
    # Scaling: c_m / k_mean ~ zeta / sqrt(k_mean).
    assert mesh_damping_ratio_to_coefficient(PARAMS, GEOMETRY, 4 * k_mean) == pytest.approx(
        ratio / 2, rel=1e-12)
    undamped = PARAMS.replace(mesh_damping_ratio=0.0)
    assert mesh_damping_ratio_to_coefficient(undamped, GEOMETRY, k_mean) == 0.0
