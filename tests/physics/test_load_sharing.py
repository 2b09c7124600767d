"""Load sharing between the pairs in contact (Pedrero; paper Section 2.3, eq. 10)."""

from __future__ import annotations

import numpy as np
import pytest

from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.physics import plant as plant_module
from gear_whine_ros.physics.geometry import gear_geometry
from gear_whine_ros.physics.load_sharing import load_share, zone_shares
from gear_whine_ros.physics.parameters import RigParameters

EPS = gear_geometry(RigParameters()).contact_ratio  # 1.7776 for the paper's pair
PERIODS = 5
TICKS_PER_PERIOD = 50  # 10 kHz sensor rate, 200 Hz mesh frequency


def test_first_double_contact_rises_from_one_third_to_two_thirds() -> None:
    assert load_share(0.0, EPS) == pytest.approx(1.0 / 3.0, abs=1e-15)
    end = EPS - 1.0  # the older pair leaves here
    assert load_share(np.nextafter(end, 0.0), EPS) == pytest.approx(2.0 / 3.0, abs=1e-12)
    assert load_share(end - 1e-9, EPS) == pytest.approx(2.0 / 3.0, abs=1e-8)
    assert load_share(0.5 * end, EPS) == pytest.approx(0.5, abs=1e-12)
    xi = np.linspace(0.0, end, 40, endpoint=False)
    shares = np.array([load_share(x, EPS) for x in xi])
    np.testing.assert_allclose(shares, (1.0 + xi / end) / 3.0, rtol=1e-12)
    assert np.all(np.diff(shares) > 0.0)


def test_single_contact_carries_everything() -> None:
    # Single contact is xi in [eps - 1, 1): at xi = 1 the next pair has just entered.
    for xi in np.linspace(EPS - 1.0, 1.0, 25, endpoint=False):
        assert load_share(xi, EPS) == 1.0
    assert load_share(1.0, EPS) == pytest.approx(2.0 / 3.0)


def test_second_double_contact_falls_from_two_thirds_to_one_third() -> None:
    assert load_share(np.nextafter(1.0, 2.0), EPS) == pytest.approx(2.0 / 3.0, abs=1e-12)
    assert load_share(1.0 + 1e-9, EPS) == pytest.approx(2.0 / 3.0, abs=1e-8)
    # 1/3 as the pair reaches eps; at eps itself it has left (contact is xi in [0, eps)).
    assert load_share(np.nextafter(EPS, 0.0), EPS) == pytest.approx(1.0 / 3.0, abs=1e-12)
    assert load_share(EPS, EPS) == 0.0
    assert load_share(0.5 * (1.0 + EPS), EPS) == pytest.approx(0.5, abs=1e-12)
    xi = np.linspace(1.0 + 1e-6, EPS, 40, endpoint=False)
    shares = np.array([load_share(x, EPS) for x in xi])
    assert np.all(np.diff(shares) < 0.0)


@pytest.mark.parametrize("xi", [-1e-12, -0.3, EPS + 1e-12, EPS + 0.4, 3.0])
def test_no_load_outside_contact(xi: float) -> None:
    assert load_share(xi, EPS) == 0.0


@pytest.mark.parametrize("eps", [1.05, 1.4, EPS, 1.95])
def test_the_two_pairs_share_the_whole_load(eps: float) -> None:
    # Interior of the double-contact zone: newest pair at xi, older at xi + 1.
    for xi in np.linspace(0.0, eps - 1.0, 203)[1:-1]:
        assert load_share(xi, eps) + load_share(xi + 1.0, eps) == pytest.approx(1.0, abs=1e-12)


def test_shares_sum_to_one_when_a_pair_enters() -> None:
    g = gear_geometry(RigParameters())
    pairs = g.pairs_in_contact(0.0)
    assert pairs == [0.0, 1.0]
    assert sum(load_share(xi, g.contact_ratio) for xi in pairs) == pytest.approx(1.0, abs=1e-12)


def test_zone_shares_agree_with_load_share() -> None:
    for xi in np.linspace(0.0, EPS - 1.0, 60, endpoint=False):
        new, old = zone_shares(xi, EPS, 0)
        assert new == pytest.approx(load_share(xi, EPS), abs=1e-14)
        if xi > 0.0:
            assert old == pytest.approx(load_share(xi + 1.0, EPS), abs=1e-14)
        assert new + old == pytest.approx(1.0, abs=1e-15)
    for xi in np.linspace(EPS - 1.0, 1.0, 20, endpoint=False):
        assert zone_shares(xi, EPS, 1) == (1.0, 0.0)
        assert load_share(xi, EPS) == 1.0
    # A frozen zone extends its formula smoothly a little past its end (no branch switch).
    new, old = zone_shares(EPS - 1.0 + 1e-9, EPS, 0)
    assert new == pytest.approx(2.0 / 3.0, abs=1e-8)
    assert old == pytest.approx(1.0 / 3.0, abs=1e-8)


@pytest.fixture(scope="module")
def mesh_columns() -> dict[str, np.ndarray]:
    plant = plant_module.Plant(RigParameters(friction="none"))
    rows = plant.run(np.full(PERIODS * TICKS_PER_PERIOD, plant.static_drive_torque))
    mesh = rows[:, plant_module.MESH]
    return {name: mesh[:, i] for i, name in enumerate(MESH_FIELDS)}


def test_kernel_split_adds_up(mesh_columns: dict[str, np.ndarray]) -> None:
    f_n = mesh_columns["normal_force"]
    assert np.all(f_n > 0.0)
    np.testing.assert_allclose(mesh_columns["normal_force_1"] + mesh_columns["normal_force_2"],
                               f_n, rtol=1e-12, atol=1e-9)


def test_kernel_split_follows_pedrero(mesh_columns: dict[str, np.ndarray]) -> None:
    xi = mesh_columns["contact_position"]
    f_n = mesh_columns["normal_force"]
    assert np.all((xi >= 0.0) & (xi < 1.0))  # newest pair
    double = xi < EPS - 1.0
    # The run covers both zones in every period (about 39 of 50 samples double).
    assert 30 * PERIODS <= np.sum(double) <= 45 * PERIODS
    expected = np.array([load_share(x, EPS) for x in xi])
    np.testing.assert_allclose(mesh_columns["normal_force_2"] / f_n, expected, rtol=0, atol=1e-9)
    # The older pair carries the rest: R(xi + 1) in double contact, nothing in single.
    older = np.array([load_share(x + 1.0, EPS) if d else 0.0 for x, d in zip(xi, double,
                                                                              strict=True)])
    np.testing.assert_allclose(mesh_columns["normal_force_1"] / f_n, older, rtol=0, atol=1e-9)
    assert np.all(mesh_columns["normal_force_1"][~double] == 0.0)
